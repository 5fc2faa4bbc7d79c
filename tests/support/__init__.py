"""The tests' shared helpers (no test module imports another): ``shapes`` (analytic surfaces, generated
files, the shared data), ``blender`` (the bpy session and test objects), ``beat`` (beats made as the importer
makes them) and ``accuracy_cases`` (the accuracy test's surfaces and stored references)."""
