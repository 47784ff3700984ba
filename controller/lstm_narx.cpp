// lstm_narx: the network of lstm_narx.h over Eigen. Weights and work buffers are sized in
// lstm_narx_create; the step multiplies column by column (matrix-vector products into
// preallocated columns), which Eigen does without a temporary, where a matrix-matrix
// product of the batch would allocate its blocking buffers on the heap.
#include "lstm_narx.h"

#include <Eigen/Dense>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <new>
#include <sstream>
#include <string>

namespace
{

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;
using StateMap = Eigen::Map<Mat, 0, Eigen::OuterStride<>>;

constexpr int kFormatVersion = 1;
constexpr int kMaxInputs = 3; // u [V], dy/dt [m/s], y [m]

double sigmoid(double x)
{
    return 1.0 / (1.0 + std::exp(-x));
}

} // namespace

struct lstm_narx {
    lstm_narx_info_t info;
    int inputs;
    double in_mean[kMaxInputs], in_scale[kMaxInputs];
    double out_mean, out_scale;
    Mat W[LSTM_NARX_MAX_DENSE];
    Vec b[LSTM_NARX_MAX_DENSE];
    Mat lstm_W, lstm_U;
    Vec lstm_b, out_W;
    double out_b;
    Mat x;                          // normalised inputs, inputs x max_batch
    Mat act[LSTM_NARX_MAX_DENSE];   // dense activations, n_l x max_batch
    Mat gates;                      // 4 H x max_batch
};

namespace
{

// The weights file's tokens, comments dropped; named reads with a reason on failure.
struct Reader {
    std::istringstream in;
    std::string error;

    bool key(const char *k)
    {
        std::string t;
        if (!error.empty())
            return false;
        if (!(in >> t) || t != k) {
            error = std::string("expected '") + k + "', found '" + t + "'";
            return false;
        }
        return true;
    }
    bool num(double *v)
    {
        if (!error.empty())
            return false;
        std::string t;
        if (!(in >> t)) {
            error = "file ends early";
            return false;
        }
        char *end = nullptr;
        *v = std::strtod(t.c_str(), &end);
        if (*end != '\0' || !std::isfinite(*v)) {
            error = "'" + t + "' is not a finite number";
            return false;
        }
        return true;
    }
    bool integer(int *v, int lo, int hi, const char *what)
    {
        double d = 0.0;
        if (!num(&d))
            return false;
        if (d < lo || d > hi || d - std::floor(d) > 0.0) {
            char buf[160];
            std::snprintf(buf, sizeof buf, "%s must be an integer in %d..%d", what, lo, hi);
            error = buf;
            return false;
        }
        *v = static_cast<int>(d);
        return true;
    }
    bool values(double *v, long n)
    {
        for (long i = 0; i < n; i++)
            if (!num(&v[i]))
                return false;
        return true;
    }
    // "name [index]" then rows x cols values, row-major in the file.
    bool matrix(const char *name, const char *index, Mat &m, int rows, int cols)
    {
        if (!key(name) || (index && !key(index)))
            return false;
        m.resize(rows, cols);
        for (int r = 0; r < rows; r++)
            for (int c = 0; c < cols; c++)
                if (!num(&m(r, c)))
                    return false;
        return true;
    }
    bool vector(const char *name, const char *index, Vec &v, int n)
    {
        if (!key(name) || (index && !key(index)))
            return false;
        v.resize(n);
        return values(v.data(), n);
    }
};

bool read_file(const char *path, std::string *text)
{
    std::ifstream f(path);
    if (!f)
        return false;
    std::ostringstream all;
    std::string line;
    while (std::getline(f, line))
        all << line.substr(0, line.find('#')) << '\n';
    *text = all.str();
    return true;
}

bool load(lstm_narx *n, const char *path, std::string *why)
{
    std::string text;
    if (!read_file(path, &text)) {
        *why = std::string("cannot read: ") + std::strerror(errno);
        return false;
    }
    Reader r;
    r.in.str(text);
    lstm_narx_info_t &in = n->info;
    int version = 0;
    r.key("lstm_narx") && r.integer(&version, kFormatVersion, kFormatVersion, "the format version") &&
        r.key("sample_period_s") && r.num(&in.sample_period_s) && r.key("inputs") &&
        r.integer(&n->inputs, 2, kMaxInputs, "inputs") && r.key("dense_layers") &&
        r.integer(&in.dense_layers, 0, LSTM_NARX_MAX_DENSE, "dense_layers") && r.key("dense_sizes");
    for (int l = 0; l < in.dense_layers; l++)
        r.integer(&in.dense_sizes[l], 1, LSTM_NARX_MAX_WIDTH, "a dense size");
    r.key("lstm_units") && r.integer(&in.lstm_units, 1, LSTM_NARX_MAX_WIDTH, "lstm_units") &&
        r.key("input_mean") && r.values(n->in_mean, n->inputs) && r.key("input_scale") &&
        r.values(n->in_scale, n->inputs) && r.key("output_mean") && r.num(&n->out_mean) &&
        r.key("output_scale") && r.num(&n->out_scale);
    if (!r.error.empty()) {
        *why = r.error;
        return false;
    }
    bool scales = n->out_scale > 0.0;
    for (int i = 0; i < n->inputs; i++)
        scales = scales && n->in_scale[i] > 0.0;
    if (!(in.sample_period_s > 0.0) || !scales) {
        *why = "sample_period_s, input_scale and output_scale must be > 0";
        return false;
    }
    const int H = in.lstm_units;
    int prev = n->inputs;
    long params = 0;
    for (int l = 0; l < in.dense_layers; l++) {
        const std::string idx = std::to_string(l + 1);
        r.matrix("W", idx.c_str(), n->W[l], in.dense_sizes[l], prev) &&
            r.vector("b", idx.c_str(), n->b[l], in.dense_sizes[l]);
        params += (long)in.dense_sizes[l] * (prev + 1);
        prev = in.dense_sizes[l];
    }
    r.matrix("lstm_W", nullptr, n->lstm_W, 4 * H, prev) && r.matrix("lstm_U", nullptr, n->lstm_U, 4 * H, H) &&
        r.vector("lstm_b", nullptr, n->lstm_b, 4 * H) && r.vector("out_W", nullptr, n->out_W, H) &&
        r.key("out_b") && r.num(&n->out_b);
    if (r.error.empty()) {
        std::string extra;
        if (r.in >> extra)
            r.error = "unexpected '" + extra + "' after out_b";
    }
    if (!r.error.empty()) {
        *why = r.error;
        return false;
    }
    in.parameters = params + 4L * H * (prev + H + 1) + H + 1;
    in.state_size = 2 * H;
    in.inputs = n->inputs;
    return true;
}

} // namespace

extern "C" {

void lstm_narx_config_default(lstm_narx_config_t *cfg)
{
    std::memset(cfg, 0, sizeof *cfg);
    cfg->max_batch = 32;
}

void lstm_narx_destroy(lstm_narx_t *net)
{
    delete net;
}

lstm_narx_t *lstm_narx_create(const lstm_narx_config_t *cfg, char *why, size_t why_bytes)
{
    lstm_narx_t *n = new (std::nothrow) lstm_narx();
    if (!n) {
        std::snprintf(why, why_bytes, "out of memory");
        return nullptr;
    }
    try {
        std::string reason;
        if (cfg->max_batch < 1) {
            std::snprintf(why, why_bytes, "lstm_narx: max_batch must be >= 1");
            goto fail;
        }
        if (!load(n, cfg->weights_file, &reason)) {
            std::snprintf(why, why_bytes, "%s: %s", cfg->weights_file, reason.c_str());
            goto fail;
        }
        n->info.max_batch = cfg->max_batch;
        n->x.resize(n->inputs, cfg->max_batch);
        for (int l = 0; l < n->info.dense_layers; l++)
            n->act[l].resize(n->info.dense_sizes[l], cfg->max_batch);
        n->gates.resize(4 * n->info.lstm_units, cfg->max_batch);
    } catch (const std::bad_alloc &) {
        std::snprintf(why, why_bytes, "out of memory");
        goto fail;
    }
    return n;
fail:
    lstm_narx_destroy(n);
    return nullptr;
}

void lstm_narx_get_info(const lstm_narx_t *net, lstm_narx_info_t *info)
{
    *info = net->info;
}

void lstm_narx_state_reset(const lstm_narx_t *net, double *state)
{
    std::memset(state, 0, sizeof(double) * (size_t)net->info.state_size);
}

int lstm_narx_step(lstm_narx_t *n, double *state, int batch, const double *u_V, const double *y_m,
                   const double *y_prev_m, double *y_next_m)
{
    if (batch < 1 || batch > n->info.max_batch)
        return LSTM_NARX_E_CONFIG;
    const int H = n->info.lstm_units;
    const double Ts = n->info.sample_period_s;
    for (int j = 0; j < batch; j++) {
        const double dy = (y_m[j] - y_prev_m[j]) / Ts;
        if (!std::isfinite(u_V[j]) || !std::isfinite(dy))
            return LSTM_NARX_E_INPUT;
        n->x(0, j) = (u_V[j] - n->in_mean[0]) / n->in_scale[0];
        n->x(1, j) = (dy - n->in_mean[1]) / n->in_scale[1];
        if (n->inputs == 3)
            n->x(2, j) = (y_m[j] - n->in_mean[2]) / n->in_scale[2];
    }
    StateMap h(state, H, batch, Eigen::OuterStride<>(2 * H));
    StateMap c(state + H, H, batch, Eigen::OuterStride<>(2 * H));
    const Mat *in = &n->x;
    for (int l = 0; l < n->info.dense_layers; l++) {
        for (int j = 0; j < batch; j++) {
            n->act[l].col(j).noalias() = n->W[l] * in->col(j);
            n->act[l].col(j) = (n->act[l].col(j) + n->b[l]).array().tanh().matrix();
        }
        in = &n->act[l];
    }
    for (int j = 0; j < batch; j++) {
        auto g = n->gates.col(j);
        g.noalias() = n->lstm_W * in->col(j);
        g.noalias() += n->lstm_U * h.col(j);
        g += n->lstm_b;
        for (int i = 0; i < H; i++) {
            const double ig = sigmoid(g(i)), fg = sigmoid(g(H + i)), gg = std::tanh(g(2 * H + i)),
                         og = sigmoid(g(3 * H + i));
            c(i, j) = fg * c(i, j) + ig * gg;
            h(i, j) = og * std::tanh(c(i, j));
        }
        y_next_m[j] = y_m[j] + n->out_mean + n->out_scale * (n->out_W.dot(h.col(j)) + n->out_b);
        if (!std::isfinite(y_next_m[j]))
            return LSTM_NARX_E_INPUT;
    }
    return LSTM_NARX_OK;
}

} // extern "C"
