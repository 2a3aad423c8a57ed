"""etcnet supervisor: validates, launches, records, shows and reports runs."""
