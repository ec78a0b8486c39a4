"""Task panels. Each module keeps its logic in a Qt-free class (testable headless) and its Qt
form in a ``Task*`` class that imports Qt only when built."""
