"""Gymnasium environments of the paper's task and their top-down rendering."""
