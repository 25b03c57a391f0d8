"""Results on disk: VTK frames and the ParaView series, CSV and JSON logs, the run folder."""
