/* An ordinary vendor pantograph FMU, FMI 2.0 co-simulation, with as little as real vendor FMUs
   have (a test FMU that is not built by pythonfmu; model description: vendor_min_pantograph.xml).

   Interface, in the vendor's units:
     input     z_wire [mm]        contact wire height (held over each step; no wire velocity)
     outputs   F_contact [N]      contact force, >= 0, pushing the wire up
               z_head [mm]        head height
     parameters (all fixed: set them before fmi2ExitInitializationMode)
               F_static [N]       static uplift force, on the frame mass            120
               v_train [km/h]     train speed (a parameter, not an input)           0
               c_aero2 [N/(km/h)^2], c_aero1 [N/(km/h)], c_aero0 [N]
                                  F_aero = c_aero2 v^2 + c_aero1 v + c_aero0, v = v_train in
                                  km/h, on the HEAD mass                            0, 0, 0
               k_contact [N/mm]   penalty contact stiffness                         50
               m_head, m_frame [kg]                                                 7.2, 15.0
               k_head [N/m]       head spring, head to frame                        4200
               k_frame [N/m]      frame spring, frame to roof                       50
               d_head [N.s/m]     head damper, head to frame                        10
               d_frame [N.s/m]    frame damper, frame to roof                       90
               z_working [mm]     working height (below)                            5300
   (defaults: the EN 50318:2002 reference pantograph, as pantograph_fmu/presets.toml
   [en50318-2002]).

   Equations. Displacements u_h (head), u_f (frame) [m], upward positive, from a reference in
   which the head is at z_working and the head spring is unstrained; w = z_wire - z_working [m]:
     m_head  u_h'' = k_head (u_f - u_h) + d_head (u_f' - u_h') + F_aero - f_c
     m_frame u_f'' = F_static - k_head (u_f - u_h) - d_head (u_f' - u_h')
                     - k_frame (u_f - u_r) - d_frame u_f'
     f_c = k_contact (u_h - w) if positive, else 0          z_head = z_working + u_h
   The frame spring's rest position u_r is where the frame stands in static contact with a wire
   at z_working: u_r = F_up / k_contact + F_static / k_head, F_up = F_static + F_aero (0 when
   F_up <= 0 or k_head = 0). So against a wire held at z_working the contact force settles to
   F_static + F_aero exactly whatever k_frame; a wire dz higher lowers it by k_eff dz (k_eff:
   k_contact, k_head and k_frame in series). This mirrors pantograph_fmu/model.py's
   initialize(..., working_height=...) (roof spring unstrained in the static equilibrium at the
   working height), with u_r fixed from the parameters at the first step.

   Life cycle, as many vendor FMUs do it: nothing is computed in initialisation mode; the outputs
   are stored values updated at the end of each fmi2DoStep, so until the first doStep F_contact
   is 0 N and z_head is the wire height. The first fmi2DoStep places the pantograph at rest in its
   static position against the wire height it then has (a 2x2 linear solve) and integrates from
   there. Each doStep integrates with fixed sub-steps of at most 0.1 ms, semi-implicit
   (symplectic) Euler: velocities from the forces at the old positions, then positions from the
   new velocities; the wire height is held over the step. The communication point must be the
   FMU's time (there is no rollback: canGetAndSetFMUstate = false); a doStep at another time is an
   error.

   Parameters are checked in fmi2ExitInitializationMode (masses > 0, k_contact > 0, springs and
   dampers >= 0, all finite): a bad one returns fmi2Error with a log message. Errors are always
   logged through the logger callback, other messages when debug logging is on. Functions the
   FMU does not support are exported anyway (fmpy binds every FMI 2.0 function by name) and
   return fmi2Error with a log message.

   Build: cc -shared -fPIC -O2 -I<fmpy>/c-code vendor_min_pantograph.c \
             -o vendor_min_pantograph.so -lm
*/

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{3d9b6f2a-71c4-4b8e-a0d5-9e2c6f14b7a3}"
#define MAX_SUBSTEP 1e-4 /* s */

enum {
    VR_Z_WIRE = 0, VR_F_CONTACT = 1, VR_Z_HEAD = 2,
    VR_F_STATIC = 10, VR_V_TRAIN = 11, VR_C_AERO2 = 12, VR_C_AERO1 = 13, VR_C_AERO0 = 14,
    VR_K_CONTACT = 15, VR_M_HEAD = 16, VR_M_FRAME = 17, VR_K_HEAD = 18, VR_K_FRAME = 19,
    VR_D_HEAD = 20, VR_D_FRAME = 21, VR_Z_WORKING = 22
};

typedef enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED } Mode;

typedef struct {
    /* parameters, in the interface units */
    double F_static, v_train, c_aero2, c_aero1, c_aero0, k_contact;
    double m_head, m_frame, k_head, k_frame, d_head, d_frame, z_working;
    /* input and outputs */
    double z_wire, F_contact, z_head;  /* mm, N, mm */
    /* state */
    double time;
    int started;                       /* the first doStep has placed the pantograph */
    double u[2], v[2];                 /* head, frame displacements [m], velocities [m/s] */
    double u_rest;                     /* frame spring rest position [m] */
    Mode mode;
} Model;

typedef struct {
    Model m;
    char *name;
    int logging;
    fmi2CallbackFunctions cb;          /* a copy of the environment's callbacks */
} Instance;

/* -- helpers ---------------------------------------------------------------------------------- */
static void logf_(Instance *inst, fmi2Status status, const char *category, const char *fmt,
                  ...) {
    char buf[512];
    size_t i;
    va_list ap;
    if (!inst || !inst->cb.logger) return;
    if (status == fmi2OK && !inst->logging) return;  /* errors and warnings always */
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (i = 0; buf[i]; i++)          /* the logger's message is a format string */
        if (buf[i] == '%') buf[i] = '_';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category, buf);
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    logf_((Instance *)c, fmi2Error, "logStatusError", "%s is not supported by this FMU",
          function);
    return fmi2Error;
}

static void defaults(Model *m) {
    memset(m, 0, sizeof *m);
    m->F_static = 120.0;
    m->v_train = 0.0;
    m->k_contact = 50.0;
    m->m_head = 7.2;
    m->m_frame = 15.0;
    m->k_head = 4200.0;
    m->k_frame = 50.0;
    m->d_head = 10.0;
    m->d_frame = 90.0;
    m->z_working = 5300.0;
    m->z_wire = 5300.0;
    m->F_contact = 0.0;
    m->z_head = m->z_wire;
    m->mode = INSTANTIATED;
}

static double aero_force(const Model *m) { /* N, v_train in km/h */
    return (m->c_aero2 * m->v_train + m->c_aero1) * m->v_train + m->c_aero0;
}

static double kc(const Model *m) { return m->k_contact * 1e3; } /* N/m */

static double wire_m(const Model *m) { return (m->z_wire - m->z_working) * 1e-3; }

static void update_outputs(Model *m) {
    double pen = m->u[0] - wire_m(m);
    m->F_contact = pen > 0.0 ? kc(m) * pen : 0.0;
    m->z_head = m->z_working + m->u[0] * 1e3;
}

/* The pantograph at rest in its static position against the current wire (the first doStep). */
static void static_start(Instance *inst) {
    Model *m = &inst->m;
    double Fa = aero_force(m), F0 = m->F_static, up = F0 + Fa;
    double k1 = m->k_head, k2 = m->k_frame, ks = kc(m), w = wire_m(m);
    double a, det, r1, r2;
    int contact;

    m->u_rest = (up > 0.0 && k1 > 0.0) ? up / ks + F0 / k1 : 0.0;
    m->v[0] = m->v[1] = 0.0;
    for (contact = 1; contact >= 0; contact--) {
        /* [k1 + ks c, -k1; -k1, k1 + k2] u = [Fa + ks c w, F0 + k2 u_rest], c = contact */
        a = k1 + (contact ? ks : 0.0);
        det = a * (k1 + k2) - k1 * k1;
        if (det == 0.0) continue;
        r1 = Fa + (contact ? ks * w : 0.0);
        r2 = F0 + k2 * m->u_rest;
        m->u[0] = (r1 * (k1 + k2) + k1 * r2) / det;
        m->u[1] = (a * r2 + k1 * r1) / det;
        if ((m->u[0] >= w) == contact) {
            m->started = 1;
            logf_(inst, fmi2OK, "logEvents",
                  "static start: head at %.4f mm, contact force %.6g N, frame spring rest at "
                  "%.4f mm above the working height", m->z_working + m->u[0] * 1e3,
                  contact ? ks * (m->u[0] - w) : 0.0, m->u_rest * 1e3);
            return;
        }
    }
    m->u[0] = m->u[1] = w;  /* no static position (e.g. no springs): start at the wire */
    m->started = 1;
    logf_(inst, fmi2Warning, "logStatusWarning",
          "no static position exists for these parameters: the head starts at the wire");
}

/* -- inquire version, logging ------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

/* -- instances --------------------------------------------------------------------------------- */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation; (void)visible;
    if (!functions) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error,
                              "logStatusError",
                              "model exchange is not supported by this FMU (co-simulation only)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error,
                              "logStatusError", "wrong GUID");
        return NULL;
    }
    inst = functions->allocateMemory ? (Instance *)functions->allocateMemory(1, sizeof *inst)
                                     : (Instance *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->cb = *functions;
    inst->name = inst->cb.allocateMemory ? (char *)inst->cb.allocateMemory(strlen(name) + 1, 1)
                                         : (char *)calloc(strlen(name) + 1, 1);
    if (inst->name) strcpy(inst->name, name);
    inst->logging = loggingOn;
    defaults(&inst->m);
    logf_(inst, fmi2OK, "logEvents", "instantiated");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return;
    if (inst->cb.freeMemory) {
        inst->cb.freeMemory(inst->name);
        inst->cb.freeMemory(inst);
    } else {
        free(inst->name);
        free(inst);
    }
}

/* -- life cycle -------------------------------------------------------------------------------- */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst) return fmi2Error;
    if (inst->m.mode != INSTANTIATED) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2SetupExperiment: only allowed after instantiation or reset");
        return fmi2Error;
    }
    inst->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    if (inst->m.mode != INSTANTIATED) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2EnterInitializationMode: only allowed after instantiation or reset");
        return fmi2Error;
    }
    inst->m.mode = INITIALIZATION;
    return fmi2OK;
}

static int check_parameter(Instance *inst, const char *name, double value, double low,
                           int strict, const char *unit) {
    if (!isfinite(value)) {
        logf_(inst, fmi2Error, "logStatusError", "bad parameter: %s must be finite, got %g",
              name, value);
        return 0;
    }
    if (strict ? value > low : value >= low) return 1;
    logf_(inst, fmi2Error, "logStatusError", "bad parameter: %s must be %s %g %s, got %g", name,
          strict ? ">" : ">=", low, unit, value);
    return 0;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    Model *m;
    int ok = 1;
    if (!inst) return fmi2Error;
    m = &inst->m;
    if (m->mode != INITIALIZATION) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2ExitInitializationMode: not in initialization mode");
        return fmi2Error;
    }
    ok &= check_parameter(inst, "m_head", m->m_head, 0.0, 1, "kg");
    ok &= check_parameter(inst, "m_frame", m->m_frame, 0.0, 1, "kg");
    ok &= check_parameter(inst, "k_contact", m->k_contact, 0.0, 1, "N/mm");
    ok &= check_parameter(inst, "k_head", m->k_head, 0.0, 0, "N/m");
    ok &= check_parameter(inst, "k_frame", m->k_frame, 0.0, 0, "N/m");
    ok &= check_parameter(inst, "d_head", m->d_head, 0.0, 0, "N.s/m");
    ok &= check_parameter(inst, "d_frame", m->d_frame, 0.0, 0, "N.s/m");
    ok &= check_parameter(inst, "F_static", m->F_static, -HUGE_VAL, 0, "N");
    ok &= check_parameter(inst, "v_train", m->v_train, -HUGE_VAL, 0, "km/h");
    ok &= check_parameter(inst, "c_aero2", m->c_aero2, -HUGE_VAL, 0, "N/(km/h)^2");
    ok &= check_parameter(inst, "c_aero1", m->c_aero1, -HUGE_VAL, 0, "N/(km/h)");
    ok &= check_parameter(inst, "c_aero0", m->c_aero0, -HUGE_VAL, 0, "N");
    ok &= check_parameter(inst, "z_working", m->z_working, -HUGE_VAL, 0, "mm");
    if (!ok) return fmi2Error;  /* stays in initialization mode */
    m->mode = STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Instance *)c)->m.mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    defaults(&((Instance *)c)->m);
    return fmi2OK;
}

/* -- values ------------------------------------------------------------------------------------ */
static double *parameter(Model *m, fmi2ValueReference vr) {
    switch (vr) {
    case VR_F_STATIC: return &m->F_static;
    case VR_V_TRAIN: return &m->v_train;
    case VR_C_AERO2: return &m->c_aero2;
    case VR_C_AERO1: return &m->c_aero1;
    case VR_C_AERO0: return &m->c_aero0;
    case VR_K_CONTACT: return &m->k_contact;
    case VR_M_HEAD: return &m->m_head;
    case VR_M_FRAME: return &m->m_frame;
    case VR_K_HEAD: return &m->k_head;
    case VR_K_FRAME: return &m->k_frame;
    case VR_D_HEAD: return &m->d_head;
    case VR_D_FRAME: return &m->d_frame;
    case VR_Z_WORKING: return &m->z_working;
    default: return NULL;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        Model *m = &inst->m;
        double *p;
        switch (vr[i]) {
        case VR_Z_WIRE: value[i] = m->z_wire; break;
        case VR_F_CONTACT: value[i] = m->F_contact; break;
        case VR_Z_HEAD: value[i] = m->z_head; break;
        default:
            p = parameter(m, vr[i]);
            if (!p) {
                logf_(inst, fmi2Error, "logStatusError",
                      "fmi2GetReal: no Real variable with value reference %u", vr[i]);
                return fmi2Error;
            }
            value[i] = *p;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        Model *m = &inst->m;
        double *p;
        if (vr[i] == VR_Z_WIRE) {
            if (!isfinite(value[i])) {
                logf_(inst, fmi2Error, "logStatusError",
                      "fmi2SetReal: z_wire set to a non-finite value");
                return fmi2Error;
            }
            m->z_wire = value[i];
            if (!m->started) m->z_head = m->z_wire;
            continue;
        }
        p = parameter(m, vr[i]);
        if (!p) {
            logf_(inst, fmi2Error, "logStatusError",
                  "fmi2SetReal: value reference %u is not an input or a parameter", vr[i]);
            return fmi2Error;
        }
        if (m->mode != INSTANTIATED && m->mode != INITIALIZATION) {
            logf_(inst, fmi2Error, "logStatusError",
                  "fmi2SetReal: value reference %u is a fixed parameter: set it before "
                  "fmi2ExitInitializationMode", vr[i]);
            return fmi2Error;
        }
        *p = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2GetInteger (the FMU has no Integer variables)");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2GetBoolean (the FMU has no Boolean variables)");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2GetString (the FMU has no String variables)");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2SetInteger (the FMU has no Integer variables)");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2SetBoolean (the FMU has no Boolean variables)");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi2OK;
    return unsupported(c, "fmi2SetString (the FMU has no String variables)");
}

/* -- stepping ---------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    Model *m;
    double u1, u2, v1, v2, h, w, Fa, ks, pen, fc, fs;
    long i, n;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst) return fmi2Error;
    m = &inst->m;
    if (m->mode != STEP) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DoStep: not in step mode (call fmi2ExitInitializationMode first)");
        return fmi2Error;
    }
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DoStep: communicationStepSize must be > 0 s, got %g at t = %g s",
              communicationStepSize, currentCommunicationPoint);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - m->time) > 1e-9 * (1.0 + fabs(m->time))) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DoStep: currentCommunicationPoint = %.9g s, but the FMU is at t = %.9g s "
              "(it cannot go back: no FMU state)", currentCommunicationPoint, m->time);
        return fmi2Error;
    }
    if (!m->started) static_start(inst);

    n = (long)ceil(communicationStepSize / MAX_SUBSTEP - 1e-9);
    if (n < 1) n = 1;
    h = communicationStepSize / (double)n;
    w = wire_m(m);
    Fa = aero_force(m);
    ks = kc(m);
    u1 = m->u[0]; u2 = m->u[1]; v1 = m->v[0]; v2 = m->v[1];
    for (i = 0; i < n; i++) {
        pen = u1 - w;
        fc = pen > 0.0 ? ks * pen : 0.0;
        fs = m->k_head * (u2 - u1) + m->d_head * (v2 - v1);
        v1 += h * (fs + Fa - fc) / m->m_head;
        v2 += h * (m->F_static - fs - m->k_frame * (u2 - m->u_rest) - m->d_frame * v2)
              / m->m_frame;
        u1 += h * v1;
        u2 += h * v2;
    }
    if (!isfinite(u1) || !isfinite(u2) || fabs(u1) > 1e3 || fabs(u2) > 1e3) {
        logf_(inst, fmi2Error, "logStatusError",
              "fmi2DoStep: the pantograph left the model's range at t = %g s (head %g m from "
              "the working height)", currentCommunicationPoint + communicationStepSize, u1);
        return fmi2Error;
    }
    m->u[0] = u1; m->u[1] = u2; m->v[0] = v1; m->v[1] = v2;
    m->time = currentCommunicationPoint + communicationStepSize;
    update_outputs(m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep (doStep is synchronous)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

/* -- FMU state, derivatives: not supported ------------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize (canSerializeFMUstate is false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate (canSerializeFMUstate is false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate (canSerializeFMUstate is false)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c,
                       "fmi2GetDirectionalDerivative (providesDirectionalDerivative is false)");
}
