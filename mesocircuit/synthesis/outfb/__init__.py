"""Output-feedback SLS synthesis (conventions section 9)."""
