"""What the tests of natmo's Python scripts share: a script without a .py name loaded as a
module, and checks that record each failure and print it as it happens."""
import importlib.machinery
import importlib.util
import sys

sys.dont_write_bytecode = True


def load_script(path, name):
    """scripts/<name> (no extension) as a module."""
    loader = importlib.machinery.SourceFileLoader(name, path)
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader))
    loader.exec_module(module)
    return module


class Checks:
    def __init__(self):
        self.failures = []

    def __call__(self, ok, what):
        if not ok:
            self.failures.append(what)
            print("FAIL:", what)

    def exit(self, summary):
        print(f"{summary}, {len(self.failures)} failure(s)")
        sys.exit(1 if self.failures else 0)
