"""SB3 training and evaluation on the qtoc environments (``python -m agents.train``)."""
