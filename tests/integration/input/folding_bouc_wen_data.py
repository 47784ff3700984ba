"""Writes u_V,y_m samples of a Bouc-Wen loop with beta + gamma < 0 (n = 1): what a
fit must not hand on as a model. The state is integrated in u with RK4 (20 substeps a
sample), independently of hysteresis/bouc_wen.c. Usage: folding_bouc_wen_data.py OUT.csv"""
import sys
import numpy as np
d, alpha, beta, gamma = 1.4e-7, 0.22, 0.001, -0.006
u = np.concatenate([np.linspace(0, 100, 400), np.linspace(100, 0, 400)[1:], np.linspace(0, 100, 400)[1:]])
h = np.zeros_like(u)
for i in range(1, len(u)):
    du = u[i] - u[i - 1]; s = np.sign(du); x = h[i - 1]; m = 20
    f = lambda z: alpha * d - beta * s * z - gamma * abs(z)
    for _ in range(m):
        k1 = f(x); k2 = f(x + du / m / 2 * k1); k3 = f(x + du / m / 2 * k2); k4 = f(x + du / m * k3)
        x += du / m / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    h[i] = x
y = d * u - h
with open(sys.argv[1], "w") as f:
    f.write("u_V,y_m\n")
    for a, b in zip(u, y):
        f.write(f"{a:.9g},{b:.9g}\n")
