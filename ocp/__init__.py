"""cycleopt jobs and studies: configuration, the minimum-time OCP, post-processing, export, CLI."""
