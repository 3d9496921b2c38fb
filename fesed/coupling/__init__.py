"""The CFD-DEM coupling: the loop (``loop.CoupledSimulation``, its ``config.CouplingConfig``), what a fluid
offers it (``protocol.CouplingFluid``) and the 1DV column and VANS channel adapters (``fluids``), building it
from configs (``build``), particle location in the fluid mesh (``locate``, ``placement``), interpolation at
particles, the mesh data of the Numba kernels, the diffusion-based averaging (eq. 10-11) and the
semi-implicit drag (``implicit_drag``)."""
