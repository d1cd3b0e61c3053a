"""Studies: analyses built from many co-simulation runs (through the sweep engine), never from physics imports.

``radiation``: the SPE-onset study of the EVE 2010 and EME 2006 flyby missions (docs/radiation-study.md).
``sensitivity``: a scenario's noise floor, from an ensemble with its Real parameters perturbed (docs/sensitivity.md).
"""
