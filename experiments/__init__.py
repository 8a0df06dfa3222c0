"""The paper experiments and demonstration systems, one module each (floor 4: above components,
systems, analysis and fmus; the CLI and the bench sit on top)."""
