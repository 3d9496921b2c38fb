"""The run loops of a scene (DEM only, fluid only, coupled) and what they share: checkpoints, failure
detectors, progress, the output-folder lock and the policy for grains that leave the domain."""
