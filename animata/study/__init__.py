"""Studies: one behaviour over many seeds, tested on held-out cases against controls
(spec: the study file; runner: `animata study run`; measure: the held-out tests; report:
`animata study report`)."""
