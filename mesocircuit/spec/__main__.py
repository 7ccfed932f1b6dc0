"""`python -m mesocircuit.spec` prints the parameter table (the README's copy must equal it)."""

from mesocircuit.spec.schema import parameter_table

print(parameter_table(), end="")
