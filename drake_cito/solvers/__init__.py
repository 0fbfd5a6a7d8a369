"""Solvers of the paper's program besides the NLP solvers of ``solve.py``: box-constrained
DDP (``ddp.py``, generic) on the program's dynamics and cost (``program_ddp.py``)."""
