"""Abstraction quality: δ (Def. 3), ε (Assumption 5), the Theorem 1 bound and the exact value loss."""
