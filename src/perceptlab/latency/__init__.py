"""Notebook 05, the chapter that spans papers: latency of the papers' networks on this machine."""
