# C tests: see tests/c/*.c
