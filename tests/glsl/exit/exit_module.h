/* The interface of exit_module.c, looked up with dlsym by test_exit_paths.c. */
#ifndef SPHNB_TEST_EXIT_MODULE_H
#define SPHNB_TEST_EXIT_MODULE_H

#include <stddef.h>

typedef struct exit_context exit_context; /* an sphnb_context */

enum { EXIT_MODULE_OK = 0, EXIT_MODULE_FAILED = 1, EXIT_MODULE_NO_GLSL = 2 };

/* Creates a GLSL context and checks one search against the CPU. */
typedef int (*exit_module_search_fn)(exit_context **out, char *why, size_t why_size);
/* Searches again on a context from exit_module_search. */
typedef int (*exit_module_search_again_fn)(exit_context *ctx, char *why, size_t why_size);
/* Creates and destroys a GLSL context; EXIT_MODULE_FAILED with the reason. */
typedef int (*exit_module_create_glsl_fn)(char *why, size_t why_size);
typedef void (*exit_module_destroy_fn)(exit_context *ctx);

#endif
