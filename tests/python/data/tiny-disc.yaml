# The tests' small fast phantom (test_pipeline.py, test_cli.py): a 22 x 22 mm plane with one
# walled tumour, a disc 7 mm across, 3 mm thick, its top 2 mm down.
name: tiny-disc
surface: {kind: plane, size: [0.022, 0.022], thickness: 0.015}
material: {youngs_modulus: 30.0e3, poisson_ratio: 0.49, friction: 0.3}
tumours:
  - {shape: disc, center: [0.001, -0.0005], radius: 0.0035, depth: 0.002, height: 0.003,
     youngs_modulus: 60.0e3}
