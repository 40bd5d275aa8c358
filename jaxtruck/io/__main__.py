"""`python -m jaxtruck.io`: every file layout as Markdown (the documentation's page)."""

from ._layouts import markdown


print(markdown(), end="")
