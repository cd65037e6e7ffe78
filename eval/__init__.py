"""Evaluation and export scripts (``python eval/evaluate.py``, ``python eval/export.py``)."""
