"""The study: grids of decoders answering Q0–Q2, sweeps and reports."""
