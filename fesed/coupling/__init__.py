"""The CFD-DEM coupling: the loop (``loop.CoupledSimulation``), building it from configs (``build``),
particle location in the fluid mesh, interpolation at particles, the mesh data of the Numba kernels, and
the diffusion-based averaging (eq. 10-11)."""
