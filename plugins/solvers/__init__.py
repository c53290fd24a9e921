"""NLP solvers: the plugins that solve the transcribed problem (Ipopt, sqpmethod, Fatrop)."""
