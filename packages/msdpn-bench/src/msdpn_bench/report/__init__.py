"""What experiments hand to readers: tables (Markdown, CSV, LaTeX, JSON) and figures (PNG)."""
