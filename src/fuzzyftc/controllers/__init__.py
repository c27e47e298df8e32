"""Controllers: the paper's DAFFTTC (eqs. 13-18) and its Lyapunov design (26)-(27)."""

from .daffttc import ROBUST_TERMS, companion_matrix, lyapunov_matrix, robust_term, sliding_variable

__all__ = ["ROBUST_TERMS", "companion_matrix", "lyapunov_matrix", "robust_term", "sliding_variable"]
