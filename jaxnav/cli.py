"""Shared CLI plumbing: bad input is one line naming the problem and exit code 2."""
import argparse


class ArgumentParser(argparse.ArgumentParser):
  """argparse without the usage dump on errors."""

  def error(self, message):
    self.exit(2, f"{self.prog}: error: {message}\n")
