"""Control algorithms of NCEER-88-0025, one module per algorithm (pure numpy/scipy cores)."""
