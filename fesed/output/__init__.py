"""What a run writes: ``summary.json`` and the closing text, particle snapshots for ParaView, fluid plots."""
