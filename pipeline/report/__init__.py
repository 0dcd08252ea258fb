"""Report rendering: figures (matplotlib -> SVG) and documents (jinja2 -> Markdown and HTML)."""
