"""Robot side: the FR3 model, the station, planning and execution."""
