"""Command-line tools for the USV formation workspace."""
