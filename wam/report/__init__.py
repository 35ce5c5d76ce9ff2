"""Reports: MLflow runs of a sweep -> pandas -> tables (md/tex/csv) and figures (png/pdf).

This package reads runs only. It never imports torch, Ray or the training/sweep code
(`wam.train`, `wam.sweep`, `wam.policies`); tests/report/test_imports.py checks that.
"""
