import click


@click.command("filter")
def filter_command() -> None:
    """(being written)"""
    raise click.ClickException("datacur filter is not written yet")
