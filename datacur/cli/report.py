import click


@click.command("report")
def report_command() -> None:
    """(being written)"""
    raise click.ClickException("datacur report is not written yet")
