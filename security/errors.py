"""The error of a secure run's credentials, apart so that every module of the package can raise it."""


class CredentialsError(ValueError):
    """A credentials folder or file that cannot be used; the text names it, in one line."""
