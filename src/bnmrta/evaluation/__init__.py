"""Evaluating allocation policies: mission families, campaigns on Dask, calibration, reports.

Modules: `policies` (allocators and rate models by name or import path), `families` (random
missions of a kind), `campaign` (the campaign file and its runs on dask.distributed), `runs`
(one mission under one policy, as table rows), `metrics` (intervals, paired differences,
calibration), `report` (report.md and its figures). Nothing is imported here, so the agents can
use `policies` without loading the rest.
"""
