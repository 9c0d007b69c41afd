"""Implementations of the domain interface (`sl3.domain`): ALFRED."""
