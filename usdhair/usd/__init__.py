"""Everything that touches OpenUSD (``pxr``) lives in this package."""

from .schemas import register_schemas

__all__ = ["register_schemas"]
