"""``python -m robust_pid_control.core.config > docs/parameters.md``"""

from robust_pid_control.core.config.markdown import markdown_reference

if __name__ == "__main__":
    print(markdown_reference(), end="")
