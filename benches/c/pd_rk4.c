/* The plain C baseline of the closed loop: RK4 (dt 1e-3) of the double-gimbal mechanism under
 * a PD law tracking a setpoint, nothing recorded. The same system, law and operation order as
 * the Rust port `c_port_pd_rk4` in benches/control.rs and the session scripts/step_bench.sh
 * creates (Figure 10 inertia: A = iz + jx = 3, D = jz - jx = 1, jy = 4; kp = kd = 4;
 * setpoint (1, 0.5)).
 *
 * Build and run: gcc -O2 -o pd_rk4 benches/c/pd_rk4.c -lm && ./pd_rk4 [STEPS] [REPEATS]
 * Prints the best ns/step over the repeats and the final state (so nothing is optimized away). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static const double A = 3.0, D = 1.0, JY = 4.0, KP = 4.0, KD = 4.0, R0 = 1.0, R1 = 0.5;
static const double H = 1e-3;

static double wrap(double e) {
    const double tau = 6.283185307179586;
    return e - tau * floor((e + 3.141592653589793) / tau);
}

static void f(const double x[4], double out[4]) {
    double u0 = -KP * wrap(x[0] - R0) - KD * x[2];
    double u1 = -KP * wrap(x[1] - R1) - KD * x[3];
    double s = sin(x[1]), c = cos(x[1]);
    double a = A + D * c * c;
    double da = -2.0 * D * s * c;
    out[0] = x[2];
    out[1] = x[3];
    out[2] = (u0 - da * x[2] * x[3]) / a;
    out[3] = (u1 + 0.5 * da * x[2] * x[2]) / JY;
}

static void run(long steps, double x[4]) {
    double k1[4], k2[4], k3[4], k4[4], y[4];
    for (long n = 0; n < steps; n++) {
        f(x, k1);
        for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * H * k1[i];
        f(y, k2);
        for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * H * k2[i];
        f(y, k3);
        for (int i = 0; i < 4; i++) y[i] = x[i] + H * k3[i];
        f(y, k4);
        for (int i = 0; i < 4; i++) x[i] += H / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

int main(int argc, char **argv) {
    long steps = argc > 1 ? atol(argv[1]) : 100000;
    int repeats = argc > 2 ? atoi(argv[2]) : 20;
    double best = 1e300, x[4] = {0, 0, 0, 0};
    for (int r = 0; r < repeats; r++) {
        x[0] = x[1] = x[2] = x[3] = 0.0;
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        run(steps, x);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double ns = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)steps;
        if (ns < best) best = ns;
    }
    printf("%.2f ns/step  final state %.17g %.17g %.17g %.17g\n", best, x[0], x[1], x[2], x[3]);
    return 0;
}
