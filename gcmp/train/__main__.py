"""`python -m gcmp.train` and `accelerate launch -m gcmp.train`."""

from gcmp.train.cli import cli

if __name__ == "__main__":
    cli()
