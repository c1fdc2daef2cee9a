"""Link impairment: a seeded UDP proxy that delays, drops, duplicates and reorders datagrams
(``spec`` parses what a link does; ``proxy`` does it). Standard library only."""
from .proxy import ImpairmentProxy
from .spec import ImpairmentError, ImpairmentSpec, parse_impairment

__all__ = ["ImpairmentProxy", "ImpairmentError", "ImpairmentSpec", "parse_impairment"]
