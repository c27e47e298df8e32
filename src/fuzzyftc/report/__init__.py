"""The reproduction report: the paper's claims as checks, the ambiguity register, the HTML page."""

from .claims import CLAIMS, evaluate_claims
from .register import REGISTER
from .reproduce import reproduce

__all__ = ["CLAIMS", "REGISTER", "evaluate_claims", "reproduce"]
