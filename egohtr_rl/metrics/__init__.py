"""Motion-accuracy metrics as WHAM / TRAM evaluate reconstructions: MPJPE, PA-, W-, WA-MPJPE, RTE, jitter, skating."""
