"""Object catalogue: the 21 query objects of the paper, built from primitives."""
from .catalog import BY_CATEGORY, CATALOG, CATEGORIES, NAMES, ObjectSpec, get_object, size_rank, word_index
from .primitives import Part

__all__ = ["BY_CATEGORY", "CATALOG", "CATEGORIES", "NAMES", "ObjectSpec", "Part", "get_object", "size_rank", "word_index"]
