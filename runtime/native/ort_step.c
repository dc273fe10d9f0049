/* The model's streaming step through onnxruntime's C API: a session opened from the step's .onnx file, every input
 * and output a tensor over a buffer the caller owns (the frame, the outputs, the state in two buffers A and B), and
 * two prepared bindings — 0 reads state A and writes B, 1 the reverse — so a call allocates nothing, copies
 * nothing and builds no feed; the caller flips which binding is current after a call that succeeds (the state
 * moves on only then), as core/stateful_step.py does over Python's IOBinding, which stays the reference.
 *
 * onnxruntime is not linked: the caller hands over the address of OrtGetApiBase from the libonnxruntime.so that
 * the installed onnxruntime wheel ships (capi/), so this library builds and cross-builds with no onnxruntime at
 * hand and always runs the wheel's own version. Its C header is not vendored either: the OrtApi is a table of
 * function pointers whose order is fixed (entries are only ever appended), so the few entries used are named
 * here by their place in it. Version 1 of the table has every one of them; a table is asked for at that version.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ort_step.h"

#define IE_API __attribute__((visibility("default")))

#define ORT_API_VERSION_ASKED 1
#define MAX_TENSORS 16
#define ERROR_BYTES 512

typedef struct OrtStatus OrtStatus;
typedef struct {
    const void *(*GetApi)(uint32_t version);
    const char *(*GetVersionString)(void);
} OrtApiBase;
typedef const OrtApiBase *(*OrtGetApiBaseFn)(void);

/* The entries of the OrtApi table used here, by index. */
enum {
    ORT_GET_ERROR_MESSAGE = 2, ORT_CREATE_ENV = 3, ORT_CREATE_SESSION = 7, ORT_RUN = 9, ORT_CREATE_SESSION_OPTIONS = 10,
    ORT_DISABLE_CPU_MEM_ARENA = 19, ORT_SET_INTRA_OP_NUM_THREADS = 24, ORT_SET_INTER_OP_NUM_THREADS = 25,
    ORT_SESSION_GET_INPUT_COUNT = 30, ORT_SESSION_GET_OUTPUT_COUNT = 31, ORT_SESSION_GET_INPUT_TYPE_INFO = 33,
    ORT_SESSION_GET_OUTPUT_TYPE_INFO = 34, ORT_SESSION_GET_INPUT_NAME = 36, ORT_SESSION_GET_OUTPUT_NAME = 37,
    ORT_CREATE_TENSOR_WITH_DATA = 49, ORT_CAST_TYPE_INFO_TO_TENSOR_INFO = 55, ORT_GET_TENSOR_ELEMENT_TYPE = 60,
    ORT_GET_DIMENSIONS_COUNT = 61, ORT_GET_DIMENSIONS = 62, ORT_CREATE_CPU_MEMORY_INFO = 69, ORT_ALLOCATOR_FREE = 76,
    ORT_GET_ALLOCATOR_WITH_DEFAULT_OPTIONS = 78, ORT_RELEASE_ENV = 92, ORT_RELEASE_STATUS = 93,
    ORT_RELEASE_MEMORY_INFO = 94, ORT_RELEASE_SESSION = 95, ORT_RELEASE_VALUE = 96, ORT_RELEASE_TYPE_INFO = 98,
    ORT_RELEASE_SESSION_OPTIONS = 100,
};

typedef const char *(*GetErrorMessageFn)(const OrtStatus *);
typedef OrtStatus *(*CreateEnvFn)(int level, const char *logid, void **out);
typedef OrtStatus *(*CreateSessionFn)(const void *env, const char *path, const void *options, void **out);
typedef OrtStatus *(*RunFn)(void *session, const void *run_options, const char *const *input_names,
                            const void *const *inputs, size_t n_inputs, const char *const *output_names,
                            size_t n_outputs, void **outputs);
typedef OrtStatus *(*CreateSessionOptionsFn)(void **out);
typedef OrtStatus *(*OptionsFn)(void *options);
typedef OrtStatus *(*OptionsIntFn)(void *options, int value);
typedef OrtStatus *(*CreateTensorFn)(const void *info, void *data, size_t bytes, const int64_t *shape, size_t rank,
                                     int element_type, void **out);
typedef OrtStatus *(*CreateCpuMemoryInfoFn)(int allocator_type, int mem_type, void **out);
typedef void (*ReleaseFn)(void *);
typedef OrtStatus *(*SessionCountFn)(const void *session, size_t *out);
typedef OrtStatus *(*SessionTypeInfoFn)(const void *session, size_t index, void **type_info);
typedef OrtStatus *(*SessionNameFn)(const void *session, size_t index, void *allocator, char **value);
typedef OrtStatus *(*CastTypeInfoFn)(const void *type_info, const void **tensor_info);
typedef OrtStatus *(*ElementTypeFn)(const void *tensor_info, int *out);
typedef OrtStatus *(*DimensionsCountFn)(const void *tensor_info, size_t *out);
typedef OrtStatus *(*DimensionsFn)(const void *tensor_info, int64_t *dims, size_t n);
typedef OrtStatus *(*GetAllocatorFn)(void **out);
typedef OrtStatus *(*AllocatorFreeFn)(void *allocator, void *p);

enum { ORT_LOGGING_LEVEL_WARNING = 2, ORT_DEVICE_ALLOCATOR = 0, ORT_MEM_TYPE_DEFAULT = 0 };

struct ie_step {
    void *const *api;
    void *env, *options, *session, *memory_info;
    RunFn run;
    size_t n_inputs, n_outputs;
    char *input_names[MAX_TENSORS], *output_names[MAX_TENSORS];
    void *inputs[2][MAX_TENSORS], *outputs[2][MAX_TENSORS];
    char error[ERROR_BYTES];
};

/* A failed call's message kept in the step (or the caller's buffer before there is one); true on failure. */
static int failed(void *const *api, OrtStatus *status, char *error, const char *what) {
    if (status == NULL) return 0;
    snprintf(error, ERROR_BYTES, "%s: %s", what, ((GetErrorMessageFn)api[ORT_GET_ERROR_MESSAGE])(status));
    ((ReleaseFn)api[ORT_RELEASE_STATUS])(status);
    return 1;
}

IE_API void ie_step_free(ie_step *s) {
    if (s == NULL) return;
    for (int b = 0; b < 2; b++)
        for (size_t i = 0; i < MAX_TENSORS; i++) {
            if (s->inputs[b][i]) ((ReleaseFn)s->api[ORT_RELEASE_VALUE])(s->inputs[b][i]);
            if (s->outputs[b][i]) ((ReleaseFn)s->api[ORT_RELEASE_VALUE])(s->outputs[b][i]);
        }
    for (size_t i = 0; i < MAX_TENSORS; i++) {
        free(s->input_names[i]);
        free(s->output_names[i]);
    }
    if (s->memory_info) ((ReleaseFn)s->api[ORT_RELEASE_MEMORY_INFO])(s->memory_info);
    if (s->session) ((ReleaseFn)s->api[ORT_RELEASE_SESSION])(s->session);
    if (s->options) ((ReleaseFn)s->api[ORT_RELEASE_SESSION_OPTIONS])(s->options);
    if (s->env) ((ReleaseFn)s->api[ORT_RELEASE_ENV])(s->env);
    free(s);
}

/* The session for ``model_path`` with the settings of core/onnx_session.py (one intra-op and one inter-op thread,
 * no CPU memory arena), or NULL with the reason in ``error`` (ERROR_BYTES). */
IE_API ie_step *ie_step_open(void *get_api_base, const char *model_path, char *error) {
    const OrtApiBase *base = ((OrtGetApiBaseFn)get_api_base)();
    void *const *api = base ? (void *const *)base->GetApi(ORT_API_VERSION_ASKED) : NULL;
    if (api == NULL) {
        snprintf(error, ERROR_BYTES, "onnxruntime %s gives no C API table of version %d",
                 base ? base->GetVersionString() : "?", ORT_API_VERSION_ASKED);
        return NULL;
    }
    ie_step *s = calloc(1, sizeof *s);
    if (s == NULL) {
        snprintf(error, ERROR_BYTES, "out of memory");
        return NULL;
    }
    s->api = api;
    s->run = (RunFn)api[ORT_RUN];
    if (failed(api, ((CreateEnvFn)api[ORT_CREATE_ENV])(ORT_LOGGING_LEVEL_WARNING, "imuedge", &s->env), error, "CreateEnv") ||
        failed(api, ((CreateSessionOptionsFn)api[ORT_CREATE_SESSION_OPTIONS])(&s->options), error, "CreateSessionOptions") ||
        failed(api, ((OptionsIntFn)api[ORT_SET_INTRA_OP_NUM_THREADS])(s->options, 1), error, "SetIntraOpNumThreads") ||
        failed(api, ((OptionsIntFn)api[ORT_SET_INTER_OP_NUM_THREADS])(s->options, 1), error, "SetInterOpNumThreads") ||
        failed(api, ((OptionsFn)api[ORT_DISABLE_CPU_MEM_ARENA])(s->options), error, "DisableCpuMemArena") ||
        failed(api, ((CreateSessionFn)api[ORT_CREATE_SESSION])(s->env, model_path, s->options, &s->session), error,
               "CreateSession") ||
        failed(api, ((CreateCpuMemoryInfoFn)api[ORT_CREATE_CPU_MEMORY_INFO])(ORT_DEVICE_ALLOCATOR, ORT_MEM_TYPE_DEFAULT,
                                                                            &s->memory_info), error, "CreateCpuMemoryInfo")) {
        ie_step_free(s);
        return NULL;
    }
    return s;
}

/* Input or output ``index`` of ``binding`` (0 or 1): the tensor ``name`` over ``bytes`` at ``data`` (ONNX element
 * type ``element_type``, ``rank`` dimensions). The caller binds every index of both bindings, in the graph's names;
 * 0 on success, -1 with the reason in ie_step_error. */
IE_API int ie_step_bind(ie_step *s, int binding, int is_output, int index, const char *name, void *data, size_t bytes,
                        const int64_t *shape, int rank, int element_type) {
    if (binding < 0 || binding > 1 || index < 0 || index >= MAX_TENSORS) {
        snprintf(s->error, ERROR_BYTES, "binding %d, tensor %d: out of range (at most %d tensors a side)", binding, index,
                 MAX_TENSORS);
        return -1;
    }
    char **names = is_output ? s->output_names : s->input_names;
    void **values = is_output ? s->outputs[binding] : s->inputs[binding];
    if (names[index] == NULL) names[index] = strdup(name);
    if (names[index] == NULL || strcmp(names[index], name) != 0) {
        snprintf(s->error, ERROR_BYTES, "tensor %d is %s in one binding and %s in the other", index,
                 names[index] ? names[index] : "(none)", name);
        return -1;
    }
    if (values[index]) ((ReleaseFn)s->api[ORT_RELEASE_VALUE])(values[index]);
    values[index] = NULL;
    if (failed(s->api, ((CreateTensorFn)s->api[ORT_CREATE_TENSOR_WITH_DATA])(s->memory_info, data, bytes, shape,
                                                                             (size_t)rank, element_type, &values[index]),
               s->error, name))
        return -1;
    size_t *count = is_output ? &s->n_outputs : &s->n_inputs;
    if ((size_t)index + 1 > *count) *count = (size_t)index + 1;
    return 0;
}

/* One run of ``binding``: its outputs written into the bound buffers. 0 on success, -1 with the reason in
 * ie_step_error (a failed run may have half-written the buffers it writes: the caller keeps its state current). */
IE_API int ie_step_run(ie_step *s, int binding) {
    return failed(s->api, s->run(s->session, NULL, (const char *const *)s->input_names, (const void *const *)s->inputs[binding],
                                 s->n_inputs, (const char *const *)s->output_names, s->n_outputs, s->outputs[binding]),
                  s->error, "Run") ? -1 : 0;
}

IE_API const char *ie_step_error(const ie_step *s) { return s->error; }

/* How many inputs (is_output 0) or outputs (1) the graph has; -1 with the reason in ie_step_error. */
IE_API int ie_step_count(ie_step *s, int is_output) {
    size_t n = 0;
    SessionCountFn count = (SessionCountFn)s->api[is_output ? ORT_SESSION_GET_OUTPUT_COUNT : ORT_SESSION_GET_INPUT_COUNT];
    return failed(s->api, count(s->session, &n), s->error, is_output ? "SessionGetOutputCount" : "SessionGetInputCount")
               ? -1 : (int)n;
}

/* The graph's input or output ``index``: its name (at most name_bytes, NUL-terminated), ONNX element type and
 * dimensions (-1 where symbolic; at most max_dims); its rank, or -1 with the reason in ie_step_error (a tensor
 * of higher rank than max_dims is an error too). What the caller checks against the manifest and sizes its
 * buffers by, as the Python session's get_inputs / get_outputs. */
IE_API int ie_step_describe(ie_step *s, int is_output, int index, char *name, size_t name_bytes, int *element_type,
                            int64_t *dims, int max_dims) {
    void *const *api = s->api;
    void *allocator = NULL, *type_info = NULL;
    const void *tensor_info = NULL;
    char *value = NULL;
    size_t rank = 0;
    int result = -1;
    SessionNameFn get_name = (SessionNameFn)api[is_output ? ORT_SESSION_GET_OUTPUT_NAME : ORT_SESSION_GET_INPUT_NAME];
    SessionTypeInfoFn get_type = (SessionTypeInfoFn)api[is_output ? ORT_SESSION_GET_OUTPUT_TYPE_INFO
                                                                  : ORT_SESSION_GET_INPUT_TYPE_INFO];
    if (failed(api, ((GetAllocatorFn)api[ORT_GET_ALLOCATOR_WITH_DEFAULT_OPTIONS])(&allocator), s->error, "GetAllocator") ||
        failed(api, get_name(s->session, (size_t)index, allocator, &value), s->error, "SessionGetName") ||
        failed(api, get_type(s->session, (size_t)index, &type_info), s->error, "SessionGetTypeInfo") ||
        failed(api, ((CastTypeInfoFn)api[ORT_CAST_TYPE_INFO_TO_TENSOR_INFO])(type_info, &tensor_info), s->error,
               "CastTypeInfoToTensorInfo"))
        goto done;
    if (tensor_info == NULL) {
        snprintf(s->error, ERROR_BYTES, "%s: not a tensor", value);
        goto done;
    }
    if (failed(api, ((ElementTypeFn)api[ORT_GET_TENSOR_ELEMENT_TYPE])(tensor_info, element_type), s->error,
               "GetTensorElementType") ||
        failed(api, ((DimensionsCountFn)api[ORT_GET_DIMENSIONS_COUNT])(tensor_info, &rank), s->error, "GetDimensionsCount"))
        goto done;
    if (rank > (size_t)max_dims) {
        snprintf(s->error, ERROR_BYTES, "%s: rank %zu, at most %d taken", value, rank, max_dims);
        goto done;
    }
    if (failed(api, ((DimensionsFn)api[ORT_GET_DIMENSIONS])(tensor_info, dims, rank), s->error, "GetDimensions")) goto done;
    snprintf(name, name_bytes, "%s", value);
    result = (int)rank;
done:
    if (value != NULL) ((AllocatorFreeFn)api[ORT_ALLOCATOR_FREE])(allocator, value);
    if (type_info != NULL) ((ReleaseFn)api[ORT_RELEASE_TYPE_INFO])(type_info);
    return result;
}
