"""When synthesis spreads its columns over worker processes by itself (n_jobs not given): the amounts of
work above which the workers are worth their start-up. Synthesis (solve.py) decides with them and the
size guard (realizations/size.py) counts the workers' memory with them, so neither imports the other."""

__all__ = ["AUTO_PARALLEL_COLUMNS", "AUTO_PARALLEL_BATCHED_WORK"]

# joblib is only worth its process start-up above this many columns (when n_jobs is not given)
AUTO_PARALLEL_COLUMNS = 2048  # (the size guard, compiler/size.py, reads it too)
# batched solves go to worker processes above this much work (columns x ball^3 x T): measured on
# 2 cores, a 100 x 100 grid (3e9) synthesizes in 10.2 s on two workers against 14.8 s serial, while
# a 10^5-node ring (7e8; cheap 7-node balls) takes 18.0 s on two against 14.5 s serial
AUTO_PARALLEL_BATCHED_WORK = 2e9
