// mixgail's TORCS bridge robot: a TORCS driver module that hands the car to a Python
// controller in lockstep.
//
// torcs-bin loads it as <libdir>/drivers/mixgail/mixgail.so (built by `mixgail torcs install`).
// Every 0.02 s of simulated time TORCS calls drive(); the robot computes the 29 sensor values
// (Racing-v0's layout and scaling), the raw SI values and the episode rules, sends them over a
// Unix SEQPACKET socket (inherited from Python as MIXGAIL_FD) and blocks until the controller
// answers with an action (STEP), a new episode (RESET) or QUIT.
//
// Resets happen without a new process: on RESET the robot marks its car finished, the race
// engine ends the race and starts the next one listed in the race config (the robot rewinds
// the engine's race counter so the list never runs out), and the start pose that the
// controller asked for is applied by wrapping the simulation module's config() call.
//
// Safety: PR_SET_PDEATHSIG kills the robot with its parent; a closed socket (EOF) or a
// controller silent for MIXGAIL_TIMEOUT seconds makes it exit as well.
//
// Protocol (little-endian, fixed layout, see protocol.py):
//   controller -> robot: Command (64 bytes)
//   robot -> controller: Hello once per process (text), then Reply per tick.

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <dlfcn.h>
#include <poll.h>
#include <sched.h>
#include <time.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <tgf.h>
#include <track.h>
#include <car.h>
#include <raceman.h>
#include <robot.h>
#include <robottools.h>

namespace {

constexpr int32_t kProtocolVersion = 2;
constexpr const char* kModuleName = "mixgail";

// ------------------------------------------------------------------ protocol
enum Op : int32_t { OP_STEP = 1, OP_RESET = 2, OP_QUIT = 3 };
enum Kind : int32_t { KIND_STEP = 1, KIND_FIRST = 2 };
// Why an episode ended at this tick (Reply::end); mirrored in protocol.py.
enum End : int32_t {
    END_NONE = 0, END_WALL = 1, END_OFFTRACK = 2, END_BACKWARDS = 3, END_STALL = 4,
    END_FINISHED = 5, END_DAMAGE = 6, END_FUEL = 7, END_TORCS = 8,
};
// Event bits of this tick (Reply::events).
constexpr int32_t EV_WALL = 1, EV_CAR = 2, EV_OFFTRACK = 4, EV_TORCS_GONE = 8;

#pragma pack(push, 1)
struct Command {
    int32_t op;
    int32_t pad;
    double steer, throttle, brake;
    double start_distance;  // m from the start line along the track; NaN: the grid position
    double start_lateral;   // m from the centre line, + left
    double start_heading;   // rad from the track direction, + left (counter-clockwise)
    double start_offset;    // m added to the start distance (noise on top of the grid's)
};
static_assert(sizeof(Command) == 64, "Command layout");

constexpr int kObsDim = 29;
// Raw values after the observation; the names go to Python in the Hello message, so adding
// one here is all it takes (keep kRawNames in the same order).
enum Raw {
    R_X, R_Y, R_Z, R_YAW, R_SPEED_X, R_SPEED_Y, R_SPEED_Z, R_YAW_RATE, R_ANGLE, R_TO_MIDDLE,
    R_TRACK_WIDTH, R_TRACK_POS, R_DIST_FROM_START, R_DISTANCE_RACED, R_REWARD, R_RPM, R_GEAR,
    R_DAMAGE, R_FUEL, R_CUR_LAP_TIME, R_LAST_LAP_TIME, R_BEST_LAP_TIME, R_TORCS_LAPS,
    R_SIM_TIME, R_SEG_ID, R_STEER_APPLIED, R_THROTTLE_APPLIED, R_BRAKE_APPLIED,
    R_STEER_LOCK, R_WHEELBASE, R_WHEEL_RADIUS, R_FRICTION_AHEAD,
    R_CURV0,  // R_CURV0 + k: signed track curvature (1/m, + left) k * kCurvStep m ahead
    kCurvSamples = 20,
    R_COUNT = R_CURV0 + kCurvSamples,
};
constexpr double kCurvStep = 10.0;
const char* const kRawNames[] = {
    "x", "y", "z", "yaw", "speed_x", "speed_y", "speed_z", "yaw_rate", "angle", "to_middle",
    "track_width", "track_pos", "dist_from_start", "distance_raced", "reward", "rpm", "gear",
    "damage", "fuel", "cur_lap_time", "last_lap_time", "best_lap_time", "torcs_laps",
    "sim_time", "seg_id", "steer_applied", "throttle_applied", "brake_applied",
    "steer_lock", "wheelbase", "wheel_radius", "friction_ahead",
};
static_assert(sizeof(kRawNames) / sizeof(kRawNames[0]) == R_CURV0, "one name per raw value");

struct Reply {
    int32_t kind;
    int32_t end;
    int32_t events;
    int32_t steps;
    float obs[kObsDim];
    float pad;
    double raw[R_COUNT];
};
#pragma pack(pop)

// ------------------------------------------------------------------ settings
// Episode rules and car settings, from MIXGAIL_* environment variables set by launch.py.
struct Settings {
    int fd = -1;
    double timeout_s = 3600.0;
    long spin_ns = 0;
    double offtrack_margin = 0.0;
    double stall_speed_kmh = 5.0;
    int stall_steps = 250;
    int backward_steps = 50;
    double backward_distance = 20.0;
    int max_laps = 0;  // 0: no lap limit
    double max_damage = 0.0;  // 0: no damage limit of ours
    double fuel = -1.0;  // litres at the start; < 0: the car's default
    int skip_prestart = 1;
    int end_on_wall = 1;
    std::string dump_path;
};

double env_num(const char* name, double dflt) {
    const char* v = getenv(name);
    if (!v || !*v) return dflt;
    char* end = nullptr;
    double x = strtod(v, &end);
    return (end && *end == '\0') ? x : dflt;
}

// ------------------------------------------------------------------ geometry
// Plain 2D description of one main-track segment, precomputed once per track.
struct Seg {
    int type;          // TR_STR, TR_LFT, TR_RGT
    int id;
    double length;     // m along the middle (curves: radius * arc)
    double width;
    double lgfromstart;
    double ox, oy;     // straight: start-right vertex
    double dx, dy;     // straight: unit direction
    double cx, cy;     // curve: centre
    double r_in, r_out;  // curve: inner and outer edge radii
    double cs;         // curve: polar angle of the start boundary
    double arc;        // curve: swept angle (> 0)
    double sigma;      // +1 left turn (angle grows along the track), -1 right turn
    double curvature;  // signed, + left
    tTrackSeg* seg;
};

std::vector<Seg> g_segs;  // indexed by tTrackSeg::id
tTrack* g_track = nullptr;

void build_geometry(tTrack* track) {
    g_segs.assign(track->nseg, Seg{});
    tTrackSeg* first = track->seg->next;  // track->seg is the last segment
    tTrackSeg* s = first;
    do {
        Seg g{};
        g.type = s->type;
        g.id = s->id;
        g.width = s->width;
        g.lgfromstart = s->lgfromstart;
        g.seg = s;
        if (s->type == TR_STR) {
            g.length = s->length;
            g.ox = s->vertex[TR_SR].x;
            g.oy = s->vertex[TR_SR].y;
            g.dx = cos(s->angle[TR_ZS]);
            g.dy = sin(s->angle[TR_ZS]);
            g.curvature = 0.0;
        } else {
            g.length = s->radius * s->arc;
            g.cx = s->center.x;
            g.cy = s->center.y;
            g.arc = s->arc;
            g.cs = s->angle[TR_CS];
            g.sigma = s->type == TR_LFT ? 1.0 : -1.0;
            g.r_in = s->type == TR_LFT ? s->radiusl : s->radiusr;
            g.r_out = s->type == TR_LFT ? s->radiusr : s->radiusl;
            g.curvature = g.sigma / s->radius;
        }
        if (s->id >= 0 && s->id < track->nseg) g_segs[s->id] = g;
        s = s->next;
    } while (s != first);
}

inline double wrap_pi(double a) {
    a = fmod(a + M_PI, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

// Exit of the ray p + t u (p, u in world coordinates) from segment g, for t > t0.
// `entered`: the boundary the ray came in through (0 none, 1 start, 2 end), never an exit.
// Returns the exit parameter and sets `how`: 0 an edge (a hit), 1 start boundary, 2 end boundary.
enum { VIA_NONE = 0, VIA_START = 1, VIA_END = 2 };

double exit_straight(const Seg& g, double px, double py, double ux, double uy, double t0,
                     int entered, int* how) {
    // Local frame: s along the segment from the start line, w to the left of the right edge.
    double rx = px - g.ox, ry = py - g.oy;
    double s0 = rx * g.dx + ry * g.dy, w0 = -rx * g.dy + ry * g.dx;
    double us = ux * g.dx + uy * g.dy, uw = -ux * g.dy + uy * g.dx;
    double best = INFINITY;
    *how = VIA_NONE;
    // The region is the rectangle 0 <= s <= length, 0 <= w <= width; the ray is inside at t0,
    // so it leaves through the first boundary it moves towards.
    if (us > 0 && entered != VIA_END) {
        double t = (g.length - s0) / us;
        if (t < best) { best = t; *how = VIA_END; }
    } else if (us < 0 && entered != VIA_START) {
        double t = -s0 / us;
        if (t < best) { best = t; *how = VIA_START; }
    }
    if (uw > 0) {
        double t = (g.width - w0) / uw;
        if (t <= best) { best = t; *how = VIA_NONE; }
    } else if (uw < 0) {
        double t = -w0 / uw;
        if (t <= best) { best = t; *how = VIA_NONE; }
    }
    if (!(best > t0)) best = t0;  // numerical guard: never step backwards
    return best;
}

// Polar angle of q (relative to the centre) measured from the start boundary in the
// direction of travel, wrapped around the middle of the arc (as RtTrackGlobal2Local does).
inline double sector_theta(const Seg& g, double qx, double qy) {
    double th = g.sigma * (atan2(qy, qx) - g.cs) - 0.5 * g.arc;
    return wrap_pi(th) + 0.5 * g.arc;
}

double exit_curve(const Seg& g, double px, double py, double ux, double uy, double t0,
                  int entered, int* how) {
    const double tol_r = 1e-6, tol_th = 1e-9;
    double qx = px - g.cx, qy = py - g.cy;  // ray origin relative to the centre
    double b = qx * ux + qy * uy, q2 = qx * qx + qy * qy;
    double best = INFINITY;
    *how = VIA_NONE;
    auto consider_circle = [&](double t, int is_outer) {
        (void)is_outer;
        if (!(t > t0) || t >= best) return;
        double x = qx + t * ux, y = qy + t * uy;
        double th = sector_theta(g, x, y);
        if (th < -tol_th || th > g.arc + tol_th) return;
        best = t;
        *how = VIA_NONE;
    };
    // Outer edge: the ray starts inside it, so the larger root is the exit.
    double c_out = q2 - g.r_out * g.r_out;
    double disc = b * b - c_out;
    if (disc >= 0) consider_circle(-b + sqrt(disc), 1);
    // Inner edge: the ray starts outside it; the smaller root is where it would enter it.
    double c_in = q2 - g.r_in * g.r_in;
    disc = b * b - c_in;
    if (disc >= 0) consider_circle(-b - sqrt(disc), 0);
    // Radial boundaries: the half-lines from the centre at the start and end angles.
    for (int which = VIA_START; which <= VIA_END; ++which) {
        if (which == entered) continue;
        double ang = which == VIA_START ? g.cs : g.cs + g.sigma * g.arc;
        double ex = cos(ang), ey = sin(ang);
        double den = ex * uy - ey * ux;  // cross(e, u)
        if (fabs(den) < 1e-15) continue;
        double t = -(ex * qy - ey * qx) / den;  // cross(e, q + t u) = 0
        if (!(t > t0) || t >= best) continue;
        double x = qx + t * ux, y = qy + t * uy;
        double along = x * ex + y * ey;
        if (along < g.r_in - tol_r || along > g.r_out + tol_r) continue;
        best = t;
        *how = which;
    }
    if (best == INFINITY) best = t0;  // numerical guard: treat as an edge here
    return best;
}

// Distance (m) from (px, py) along direction `dir` (rad) to the first main-track edge, walking
// the connected segments from `start` (so a road that crosses this one is not an edge).
double cast_ray(int start, double px, double py, double dir, double max_range) {
    double ux = cos(dir), uy = sin(dir);
    int id = start;
    int entered = VIA_NONE;
    double t = 0.0;
    const int n = static_cast<int>(g_segs.size());
    for (int iter = 0; iter < 4 * n + 16; ++iter) {
        const Seg& g = g_segs[id];
        int how = VIA_NONE;
        double te = g.type == TR_STR ? exit_straight(g, px, py, ux, uy, t, entered, &how)
                                     : exit_curve(g, px, py, ux, uy, t, entered, &how);
        if (te >= max_range) return max_range;
        if (how == VIA_NONE) return te;
        t = te;
        if (how == VIA_END) {
            id = g.seg->next->id;
            entered = VIA_START;
        } else {
            id = g.seg->prev->id;
            entered = VIA_END;
        }
    }
    return t;
}

// Distance from the start line of the centre-line point nearest to a local position.
double local_dist_from_start(const tTrkLocPos& p) {
    const tTrackSeg* s = p.seg;
    return s->lgfromstart + (s->type == TR_STR ? p.toStart : p.toStart * s->radius);
}

// ------------------------------------------------------------------ state
Settings g_cfg;
tfSimConfig g_sim_config = nullptr;  // the simulation module's own config()
tCarElt* g_car = nullptr;
bool g_hello_sent = false;
bool g_have_start = false;
double g_start_distance = NAN, g_start_lateral = 0.0, g_start_heading = 0.0;
double g_start_offset = 0.0;
bool g_race_running = false;  // a race started whose end the controller has not asked for

// Episode state, cleared at each new race.
struct Episode {
    bool first_sent = false;  // the first observation of this race went out
    bool finishing = false;   // RESET received: the car is marked finished
    int steps = 0;
    int stall = 0;
    int backward = 0;
    double dist0 = 0.0;       // distRaced at the first observation
    double best = 0.0;        // furthest distance raced this episode
    double steer = 0.0, throttle = 0.0, brake = 1.0;
    Reply last{};             // the last reply sent
} g_ep;

// The race engine's ReInfo (exported by libraceengine.so, which torcs-bin links).
tRmInfo* race_engine() {
    static tRmInfo** sym = reinterpret_cast<tRmInfo**>(dlsym(RTLD_DEFAULT, "ReInfo"));
    return sym ? *sym : nullptr;
}

[[noreturn]] void die(const char* why) {
    fprintf(stderr, "mixgail bridge: %s\n", why);
    fflush(stderr);
    _exit(3);
}

void send_all(const void* buf, size_t n) {
    for (;;) {
        ssize_t k = send(g_cfg.fd, buf, n, MSG_NOSIGNAL);
        if (k == static_cast<ssize_t>(n)) return;
        if (k < 0 && errno == EINTR) continue;
        _exit(0);  // the controller is gone
    }
}

// One recv of a command: true when a whole one arrived, false when there is none yet (or a
// signal came first); exits when the controller closed the socket or sent a broken message.
bool take_command(Command& c, int flags) {
    ssize_t k = recv(g_cfg.fd, &c, sizeof(c), flags);
    if (k == static_cast<ssize_t>(sizeof(c))) return true;
    if (k < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) return false;
    _exit(0);
}

// Polls for up to MIXGAIL_SPIN_US: a command that arrives while this thread is still running
// needs no wake-up, and a wake-up across CPUs (an inter-processor interrupt, a VM exit under
// a hypervisor) costs tens of microseconds, more than a whole simulation step. Each attempt
// yields, so a controller sharing this CPU is not starved.
bool spin_for_command(Command& c) {
    timespec t0{}, t{};
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        if (take_command(c, MSG_DONTWAIT)) return true;
        clock_gettime(CLOCK_MONOTONIC, &t);
        if ((t.tv_sec - t0.tv_sec) * 1000000000L + (t.tv_nsec - t0.tv_nsec) > g_cfg.spin_ns)
            return false;
        sched_yield();
    }
}

// The next command (spinning first, then blocking); exits when the controller is gone or
// silent too long.
Command recv_command() {
    Command c{};
    if (g_cfg.spin_ns <= 0 || !spin_for_command(c)) {
        for (;;) {
            if (g_cfg.timeout_s > 0) {
                pollfd pfd{g_cfg.fd, POLLIN, 0};
                int r = poll(&pfd, 1, static_cast<int>(g_cfg.timeout_s * 1000.0));
                if (r == 0) die("no command from the controller within MIXGAIL_TIMEOUT");
                if (r < 0) {
                    if (errno == EINTR) continue;
                    _exit(0);
                }
            }
            if (take_command(c, 0)) break;
        }
    }
    if (c.op == OP_QUIT) _exit(0);
    return c;
}

void store_start(const Command& c) {
    g_start_distance = c.start_distance;
    g_start_lateral = std::isfinite(c.start_lateral) ? c.start_lateral : 0.0;
    g_start_heading = std::isfinite(c.start_heading) ? c.start_heading : 0.0;
    g_start_offset = std::isfinite(c.start_offset) ? c.start_offset : 0.0;
    g_have_start = true;
}

void send_hello(tTrack* track) {
    std::string h = "mixgail-bridge " + std::to_string(kProtocolVersion) + "\n";
    h += "track " + std::string(track->internalname ? track->internalname : "?") + "\n";
    char buf[96];
    snprintf(buf, sizeof(buf), "length %.17g\nwidth %.17g\nnseg %d\nobs %d\n",
             static_cast<double>(track->length), static_cast<double>(track->width), track->nseg,
             kObsDim);
    h += buf;
    h += "raw";
    for (const char* n : kRawNames) h += std::string(" ") + n;
    for (int k = 0; k < kCurvSamples; ++k) {
        snprintf(buf, sizeof(buf), " curv_%03d", static_cast<int>(k * kCurvStep));
        h += buf;
    }
    h += "\nend\n";
    send_all(h.data(), h.size());
}

// Writes the main-track segments as a text table (for tests and the ray-cast reference).
void dump_track(const std::string& path) {
    FILE* f = fopen(path.c_str(), "w");
    if (!f) return;
    fprintf(f, "# id type length width lgfromstart ox oy dx dy cx cy r_in r_out cs arc sigma "
               "prev next\n");
    for (const Seg& g : g_segs) {
        fprintf(f, "%d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g "
                   "%.17g %.17g %.17g %d %d\n",
                g.id, g.type, g.length, g.width, g.lgfromstart, g.ox, g.oy, g.dx, g.dy, g.cx,
                g.cy, g.r_in, g.r_out, g.cs, g.arc, g.sigma, g.seg->prev->id, g.seg->next->id);
    }
    fclose(f);
}

// Moves the car from the grid pose TORCS chose to the requested start pose: `distance` m
// from the start line (NaN: the grid's) plus `offset` m, `lateral` m left of the centre line, turned by
// `heading` rad from the track direction, at the grid's height above the road.
void apply_start_pose(tCarElt* car) {
    if (!g_have_start || g_track == nullptr) return;
    tTrkLocPos grid = car->_trkPos;
    double lift = car->_pos_Z - RtTrackHeightL(&grid);
    double dist = std::isfinite(g_start_distance) ? g_start_distance : local_dist_from_start(grid);
    dist += g_start_offset;
    const double len = g_track->length;
    dist = fmod(dist, len);
    if (dist < 0) dist += len;
    tTrackSeg* s = g_track->seg->next;  // the first segment
    for (int i = 0; i < g_track->nseg - 1; ++i) {
        double seglen = s->type == TR_STR ? s->length : s->radius * s->arc;
        if (dist < s->lgfromstart + seglen) break;
        s = s->next;
    }
    tTrkLocPos p{};
    p.seg = s;
    p.type = TR_LPOS_MAIN;
    double along = std::max(0.0, dist - s->lgfromstart);
    p.toStart = s->type == TR_STR ? along : along / s->radius;
    p.toMiddle = g_start_lateral;
    p.toRight = 0.5 * s->width + g_start_lateral;
    p.toLeft = 0.5 * s->width - g_start_lateral;
    tdble x = 0, y = 0;
    RtTrackLocal2Global(&p, &x, &y, TR_TORIGHT);
    double heading = s->angle[TR_ZS];
    if (s->type == TR_LFT) heading += p.toStart;
    if (s->type == TR_RGT) heading -= p.toStart;
    double yaw = fmod(heading + g_start_heading, 2.0 * M_PI);
    if (yaw < 0) yaw += 2.0 * M_PI;
    car->_trkPos = p;
    car->_pos_X = x;
    car->_pos_Y = y;
    car->_pos_Z = RtTrackHeightL(&p) + lift;
    car->_yaw = yaw;
}

// The simulation module's config() with the start pose applied first.
void config_with_start(tCarElt* car, tRmInfo* info) {
    apply_start_pose(car);
    g_sim_config(car, info);
}

// ------------------------------------------------------------------ controls
// Automatic gearbox: up near the rev limit, down when the lower gear has room (hysteresis
// between the two thresholds keeps it from hunting).
int auto_gear(const tCarElt* car) {
    int gear = car->_gear;
    if (gear <= 0) return 1;
    const double redline = car->_enginerpmRedLine;
    const double omega = car->_speed_x / car->_wheelRadius(REAR_RGT);
    const int top = car->_gearNb - 1 - car->_gearOffset;
    const double ratio = car->_gearRatio[gear + car->_gearOffset];
    if (gear < top && omega * ratio > 0.92 * redline) return gear + 1;
    if (gear > 1 && omega * car->_gearRatio[gear - 1 + car->_gearOffset] < 0.80 * redline)
        return gear - 1;
    return gear;
}

void apply_controls(tCarElt* car) {
    car->_steerCmd = static_cast<tdble>(g_ep.steer);
    car->_accelCmd = static_cast<tdble>(g_ep.throttle);
    car->_brakeCmd = static_cast<tdble>(g_ep.brake);
    car->_clutchCmd = 0.0f;
    car->_gearCmd = auto_gear(car);
}

double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

// ------------------------------------------------------------------ observation
// Fills r.obs / r.raw for the car's current state and evaluates the episode rules.
void observe(tCarElt* car, tSituation* s, Reply& r, bool first) {
    const tTrkLocPos& p = car->_trkPos;
    const tTrackSeg* seg = p.seg;
    const double x = car->_pos_X, y = car->_pos_Y, yaw = car->_yaw;
    const double width = seg->width;
    const double to_middle = p.toMiddle;
    const double track_pos = to_middle / (0.5 * width);
    const double angle = wrap_pi(RtTrackSideTgAngleL(const_cast<tTrkLocPos*>(&p)) - yaw);
    const bool on_track = fabs(to_middle) <= 0.5 * width;

    r.obs[0] = static_cast<float>(angle / M_PI);
    for (int k = 0; k < 19; ++k) {
        double d = 0.0;  // off the track every range finder reads 0: the edge is behind it
        if (on_track) {
            double off = (-90.0 + 10.0 * k) * M_PI / 180.0;  // clockwise: sensor 0 looks left
            d = cast_ray(seg->id, x, y, yaw - off, 200.0);
        }
        r.obs[1 + k] = static_cast<float>(clampd(d / 200.0, 0.0, 1.0));
    }
    r.obs[20] = static_cast<float>(clampd(track_pos, -2.0, 2.0));
    const double kmh = 3.6;
    r.obs[21] = static_cast<float>(clampd(car->_speed_x * kmh / 300.0, -2.0, 2.0));
    r.obs[22] = static_cast<float>(clampd(car->_speed_y * kmh / 300.0, -2.0, 2.0));
    r.obs[23] = static_cast<float>(clampd(car->_speed_z * kmh / 300.0, -2.0, 2.0));
    for (int i = 0; i < 4; ++i)  // FR, FL, RR, RL
        r.obs[24 + i] = static_cast<float>(clampd(car->_wheelSpinVel(i) / 100.0, -5.0, 5.0));
    const double rpm = car->_enginerpm * 60.0 / (2.0 * M_PI);
    r.obs[28] = static_cast<float>(clampd(rpm / 10000.0, 0.0, 1.0));
    r.pad = 0.0f;

    // The true reward (gym_torcs's progress), speed in km/h.
    const double v = car->_speed_x * kmh;
    const double reward = v * cos(angle) - fabs(v * sin(angle)) - v * fabs(track_pos);

    if (first) {
        g_ep.dist0 = car->_distRaced;
        g_ep.best = 0.0;
        g_ep.stall = 0;
        g_ep.backward = 0;
        g_ep.steps = 0;
    } else {
        g_ep.steps += 1;
    }
    const double dist = car->_distRaced - g_ep.dist0;
    if (dist > g_ep.best) g_ep.best = dist;

    double* w = r.raw;
    w[R_X] = x; w[R_Y] = y; w[R_Z] = car->_pos_Z; w[R_YAW] = yaw;
    w[R_SPEED_X] = car->_speed_x; w[R_SPEED_Y] = car->_speed_y; w[R_SPEED_Z] = car->_speed_z;
    w[R_YAW_RATE] = car->_yaw_rate; w[R_ANGLE] = angle; w[R_TO_MIDDLE] = to_middle;
    w[R_TRACK_WIDTH] = width; w[R_TRACK_POS] = track_pos;
    w[R_DIST_FROM_START] = local_dist_from_start(p); w[R_DISTANCE_RACED] = dist;
    w[R_REWARD] = first ? 0.0 : reward; w[R_RPM] = rpm; w[R_GEAR] = car->_gear;
    w[R_DAMAGE] = car->_dammage; w[R_FUEL] = car->_fuel;
    w[R_CUR_LAP_TIME] = car->_curLapTime; w[R_LAST_LAP_TIME] = car->_lastLapTime;
    w[R_BEST_LAP_TIME] = car->_bestLapTime; w[R_TORCS_LAPS] = car->_laps;
    w[R_SIM_TIME] = s->currentTime; w[R_SEG_ID] = seg->id;
    w[R_STEER_APPLIED] = g_ep.steer; w[R_THROTTLE_APPLIED] = g_ep.throttle;
    w[R_BRAKE_APPLIED] = g_ep.brake;
    // Car constants (what a driver working from the sensors needs to know about the car).
    w[R_STEER_LOCK] = car->_steerLock;
    w[R_WHEELBASE] = fabs(car->priv.wheel[FRNT_RGT].relPos.x - car->priv.wheel[REAR_RGT].relPos.x);
    w[R_WHEEL_RADIUS] = car->_wheelRadius(REAR_RGT);
    // Curvature ahead along the centre line, from the car's projection.
    {
        const tTrackSeg* cs = seg;
        double left = (cs->type == TR_STR ? cs->length : cs->radius * cs->arc) -
                      (cs->type == TR_STR ? p.toStart : p.toStart * cs->radius);
        double ahead = 0.0;
        double friction = seg->surface ? static_cast<double>(seg->surface->kFriction) : INFINITY;
        for (int k = 0; k < kCurvSamples; ++k) {
            double target = k * kCurvStep;
            while (ahead + left < target) {
                ahead += left;
                cs = cs->next;
                left = cs->type == TR_STR ? cs->length : cs->radius * cs->arc;
            }
            w[R_CURV0 + k] = g_segs[cs->id].curvature;
            // The road's friction coefficient (surfaces.xml: asphalt 1.2-1.4, dirt and
            // sand 0.6-0.9), the lowest over the stretch the curvature samples cover.
            if (cs->surface) friction = std::min(friction, static_cast<double>(cs->surface->kFriction));
        }
        w[R_FRICTION_AHEAD] = std::isfinite(friction) ? friction : 1.0;
    }

    // Events and episode rules.
    int events = 0;
    const int coll = car->priv.collision;
    car->priv.collision = 0;  // never cleared in console mode: clear it after reading
    if (coll & SEM_COLLISION_XYSCENE) events |= EV_WALL;
    if (coll & SEM_COLLISION_CAR) events |= EV_CAR;
    if (fabs(to_middle) > 0.5 * width + g_cfg.offtrack_margin) events |= EV_OFFTRACK;
    int end = END_NONE;
    if (!first) {
        g_ep.backward = cos(angle) < 0.0 ? g_ep.backward + 1 : 0;
        g_ep.stall = v < g_cfg.stall_speed_kmh ? g_ep.stall + 1 : 0;
        const int st = car->_state;
        if ((events & EV_WALL) && g_cfg.end_on_wall) end = END_WALL;
        else if (events & EV_OFFTRACK) end = END_OFFTRACK;
        else if ((st & RM_CAR_STATE_BROKEN) ||
                 (g_cfg.max_damage > 0 && car->_dammage > g_cfg.max_damage)) end = END_DAMAGE;
        else if ((st & RM_CAR_STATE_OUTOFGAS) || car->_fuel <= 0.0f) end = END_FUEL;
        else if (st & (RM_CAR_STATE_ELIMINATED | RM_CAR_STATE_DNF)) end = END_TORCS;
        else if (g_ep.backward >= g_cfg.backward_steps ||
                 dist < g_ep.best - g_cfg.backward_distance) end = END_BACKWARDS;
        else if (g_ep.stall >= g_cfg.stall_steps) end = END_STALL;
        else if (g_cfg.max_laps > 0 && dist >= g_cfg.max_laps * g_track->length) end = END_FINISHED;
    }
    r.kind = first ? KIND_FIRST : KIND_STEP;
    r.end = end;
    r.events = events;
    r.steps = g_ep.steps;
}

// Ends the current race at once: the engine sees every car finished after this tick, and
// its console loop (which otherwise simulates 2 s before looking) stops right away.
void finish_race(tCarElt* car) {
    car->_state |= RM_CAR_STATE_FINISH;
    if (tRmInfo* re = race_engine()) re->_reCurTime += 1.0e3;
    g_ep.finishing = true;
    g_ep.steer = 0.0;
    g_ep.throttle = 0.0;
    g_ep.brake = 1.0;
}

// Reads commands until one lets the simulation go on.
void serve(tCarElt* car) {
    Command c = recv_command();
    if (c.op == OP_RESET) {
        store_start(c);
        finish_race(car);
    } else {
        g_ep.steer = clampd(std::isfinite(c.steer) ? c.steer : 0.0, -1.0, 1.0);
        g_ep.throttle = clampd(std::isfinite(c.throttle) ? c.throttle : 0.0, 0.0, 1.0);
        g_ep.brake = clampd(std::isfinite(c.brake) ? c.brake : 0.0, 0.0, 1.0);
    }
    apply_controls(car);
}

// ------------------------------------------------------------------ robot callbacks
void rb_new_track(int, tTrack* track, void* car_handle, void** car_settings, tSituation*) {
    *car_settings = nullptr;
    if (g_track != track) {
        g_track = track;
        build_geometry(track);
        if (!g_cfg.dump_path.empty()) dump_track(g_cfg.dump_path);
    }
    if (!g_hello_sent) {
        send_hello(track);
        g_hello_sent = true;
        Command c = recv_command();  // the first RESET: where to start
        store_start(c);
    } else if (g_race_running && !g_ep.finishing) {
        // The previous race ended without a RESET: TORCS removed the car (destroyed, out of
        // fuel, eliminated) and stopped calling drive(). Report it, then take the RESET.
        Reply r = g_ep.last;
        r.kind = KIND_STEP;
        r.end = END_TORCS;
        r.events |= EV_TORCS_GONE;
        r.steps = g_ep.steps + 1;
        send_all(&r, sizeof(r));
        Command c = recv_command();
        if (c.op == OP_RESET) store_start(c);
    }
    g_race_running = false;
    // Start pose: wrap the simulation module's config() (loaded afresh for every race).
    if (tRmInfo* re = race_engine()) {
        if (re->_reSimItf.config != config_with_start) {
            g_sim_config = re->_reSimItf.config;
            re->_reSimItf.config = config_with_start;
        }
    }
    if (g_cfg.fuel >= 0.0) {
        double tank = GfParmGetNum(car_handle, SECT_CAR, PRM_TANK, nullptr, 100.0f);
        GfParmSetNum(car_handle, SECT_CAR, PRM_FUEL, nullptr,
                     static_cast<tdble>(std::min(g_cfg.fuel, tank)));
    }
}

void rb_new_race(int, tCarElt* car, tSituation*) {
    g_car = car;
    g_ep = Episode{};
    g_race_running = true;
    car->priv.collision = 0;
    // Rewind the engine's race counter: the race list (two entries) never runs out.
    if (tRmInfo* re = race_engine()) {
        GfParmSetNum(re->results, RE_SECT_CURRENT, RE_ATTR_CUR_RACE, nullptr, 1);
    }
}

bool reply_finite(const Reply& r) {
    for (float v : r.obs)
        if (!std::isfinite(v)) return false;
    for (double v : r.raw)
        if (!std::isfinite(v)) return false;
    return true;
}

void rb_drive(int, tCarElt* car, tSituation* s) {
    if (s->_raceState & RM_RACE_PRESTART) {
        // Standing on the grid: skip the rest of the engine's 2 s countdown.
        car->_brakeCmd = 1.0f;
        car->_accelCmd = 0.0f;
        if (g_cfg.skip_prestart) s->currentTime = -0.5 * RCM_MAX_DT_SIMU;
        return;
    }
    if (g_ep.finishing) {  // waiting for the engine to close the race
        apply_controls(car);
        return;
    }
    Reply& r = g_ep.last;
    const bool first = !g_ep.first_sent;
    const Reply before = r;
    observe(car, s, r, first);
    if (!reply_finite(r) && !first) {
        // The simulation blew up (NaN or inf in the car's state, seen once in ~20M steps):
        // end the episode on the last finite values, as TORCS's own ends do (truncation).
        const int32_t steps = r.steps;
        r = before;
        r.steps = steps;
        r.end = END_TORCS;
        r.events |= EV_TORCS_GONE;
    }
    g_ep.first_sent = true;
    send_all(&r, sizeof(r));
    serve(car);
}

int rb_pit_cmd(int, tCarElt*, tSituation*) { return ROB_PIT_IM; }
void rb_end_race(int, tCarElt*, tSituation*) {}
void rb_shutdown(int) {}

int init_robot(int index, void* pt) {
    tRobotItf* itf = static_cast<tRobotItf*>(pt);
    itf->rbNewTrack = rb_new_track;
    itf->rbNewRace = rb_new_race;
    itf->rbEndRace = rb_end_race;
    itf->rbDrive = rb_drive;
    itf->rbPitCmd = rb_pit_cmd;
    itf->rbShutdown = rb_shutdown;
    itf->index = index;
    return 0;
}

// Once per process: the socket, the settings and the tie to the parent's life.
void init_process() {
    static bool done = false;
    if (done) return;
    done = true;
    // Die with the controller: SIGKILL when the parent goes, and exit now if it already went.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    const double parent = env_num("MIXGAIL_PARENT_PID", -1.0);
    if (parent > 0 && getppid() != static_cast<pid_t>(parent)) _exit(0);
    g_cfg.fd = static_cast<int>(env_num("MIXGAIL_FD", -1.0));
    if (g_cfg.fd < 0) die("MIXGAIL_FD is not set: this robot runs under mixgail only");
    g_cfg.timeout_s = env_num("MIXGAIL_TIMEOUT", g_cfg.timeout_s);
    g_cfg.spin_ns = static_cast<long>(1000.0 * env_num("MIXGAIL_SPIN_US", 0.0));
    g_cfg.offtrack_margin = env_num("MIXGAIL_OFFTRACK_MARGIN", g_cfg.offtrack_margin);
    g_cfg.stall_speed_kmh = env_num("MIXGAIL_STALL_SPEED", g_cfg.stall_speed_kmh);
    g_cfg.stall_steps = static_cast<int>(env_num("MIXGAIL_STALL_STEPS", g_cfg.stall_steps));
    g_cfg.backward_steps =
        static_cast<int>(env_num("MIXGAIL_BACKWARD_STEPS", g_cfg.backward_steps));
    g_cfg.backward_distance = env_num("MIXGAIL_BACKWARD_DISTANCE", g_cfg.backward_distance);
    g_cfg.max_laps = static_cast<int>(env_num("MIXGAIL_MAX_LAPS", g_cfg.max_laps));
    g_cfg.max_damage = env_num("MIXGAIL_MAX_DAMAGE", g_cfg.max_damage);
    g_cfg.fuel = env_num("MIXGAIL_FUEL", g_cfg.fuel);
    g_cfg.skip_prestart = static_cast<int>(env_num("MIXGAIL_SKIP_PRESTART", 1));
    g_cfg.end_on_wall = static_cast<int>(env_num("MIXGAIL_END_ON_WALL", 1));
    if (const char* d = getenv("MIXGAIL_TRACK_DUMP")) g_cfg.dump_path = d;
}

}  // namespace

// Module entry point, named like the module (TORCS looks it up by the file name). The name
// and description are heap copies: TORCS frees them when it unloads the module.
extern "C" int mixgail(tModInfo* mod) {
    init_process();
    memset(mod, 0, MAX_MOD_ITF * sizeof(tModInfo));
    mod[0].name = strdup(kModuleName);
    mod[0].desc = strdup("mixgail lockstep bridge to a Python controller");
    mod[0].fctInit = init_robot;
    mod[0].gfId = ROB_IDENT;
    mod[0].index = 0;
    return 0;
}

extern "C" int mixgailShut() { return 0; }
