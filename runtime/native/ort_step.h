/* The model step through onnxruntime's C API (ort_step.c), for the compiled paths that call it. */
#ifndef IMUEDGE_ORT_STEP_H
#define IMUEDGE_ORT_STEP_H

typedef struct ie_step ie_step;

/* One run of ``binding`` (0 or 1); 0 on success, -1 with the reason in ie_step_error. */
__attribute__((visibility("default"))) int ie_step_run(ie_step *s, int binding);

#endif
