/*
 * The GL side of a GLSL search, run on the library's GL thread. A pass is:
 * bind the destination FBO, set the viewport, bind the source textures, set
 * the uniforms, draw one full-screen triangle; ping-pong where a pass reads
 * what the previous one wrote. Every slot-indexed texture is 2^width_log2
 * texels wide and holds slot s in 4 x 4 tiles of consecutive slots
 * (shaders/slotLayout.glsl, sphnb__glsl_texel), so N is tiled over rows and
 * limited by the texture size only (2^28 at 16384 x 16384).
 *
 * Passes (shaders/):
 *   gridMap       cell coordinates -> (key, index) entries, padded to 2^m
 *   bitonicSort   compare-exchange passes, ping-pong, with
 *   bitonicTile   the in-tile steps 8, 4, 2, 1 of each stage in one pass
 *   cellStarts    dense key space: first sorted slot of every cell key, or
 *   cellRanges    sparse key space: per occupied cell, each stencil row's slots
 *   reorder       in-cell positions (and, with point sets or masks, the
 *                 particles' roles) gathered into sorted order
 *   neighbourMap  per particle, neighbour ranks [28 c, 28 c + 28) and meta
 */
#include "glsl_internal.h"

#include <GL/glew.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern const char sphnb__shader_fullscreen_vert[];
extern const char sphnb__shader_slotLayout_glsl[];
extern const char sphnb__shader_gridMap_frag[];
extern const char sphnb__shader_bitonicSort_frag[];
extern const char sphnb__shader_bitonicTile_frag[];
extern const char sphnb__shader_cellRanges_frag[];
extern const char sphnb__shader_cellStarts_frag[];
extern const char sphnb__shader_reorder_frag[];
extern const char sphnb__shader_neighbourMap_frag[];

enum { P_GRID, P_SORT, P_TILE, P_RANGES, P_STARTS, P_REORDER, P_NMAP, P_COUNT };

struct sphnb_gl_state {
    GLuint program[P_COUNT];
    GLuint vao;
    /* per size */
    uint32_t size;
    int width_log2;
    uint32_t height;
    GLuint tex_cells, tex_offsets, tex_sort[2], tex_ranges[5], tex_particles, tex_nmap[8];
    GLuint fbo_sort[2], fbo_ranges, fbo_particles, fbo_nmap;
    GLuint tex_roles;             /* RG32UI: roles uploaded */
    /* the particles and, in slot order, their roles and (R / h)^2 bits
     * (RGBA32UI, filtered or per-particle searches) */
    GLuint tex_particle_roles[2];
    GLuint fbo_particles_roles;   /* reorder with roles: two attachments */
    GLuint tex_meta_next, fbo_nmap_next; /* draws after the first keep draw 0's meta */
    uint32_t table_size;
    int table_width_log2;
    GLuint tex_table, fbo_table;
    int sorted; /* which tex_sort holds the sorted entries */
    /* sort uniform locations */
    GLint sort_entries, sort_width, sort_distance, sort_block, sort_two;
    GLint tile_entries, tile_width, tile_block;
};

/* ---- programs ---- */

static GLuint compile(GLenum type, const char *version, const char *body, const char *name,
                      char *message, size_t message_size)
{
    GLuint s = glCreateShader(type);
    /* #version, then (fragment passes) the slot layout, then the pass */
    const char *parts[3] = {version, sphnb__shader_slotLayout_glsl, body};
    if (type == GL_FRAGMENT_SHADER)
        glShaderSource(s, 3, parts, NULL);
    else {
        parts[1] = body;
        glShaderSource(s, 2, parts, NULL);
    }
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[160] = "";
        glGetShaderInfoLog(s, sizeof log, NULL, log);
        snprintf(message, message_size, "GLSL: shader %s does not compile: %s", name, log);
        glDeleteShader(s);
        return 0;
    }
    return s;
}

static GLuint link(GLuint vert, const char *version, const char *frag_body, const char *name,
                   char *message, size_t message_size)
{
    GLuint frag = compile(GL_FRAGMENT_SHADER, version, frag_body, name, message, message_size);
    if (!frag) return 0;
    GLuint p = glCreateProgram();
    glAttachShader(p, vert);
    glAttachShader(p, frag);
    glLinkProgram(p);
    glDeleteShader(frag);
    GLint ok = 0;
    glGetProgramiv(p, GL_LINK_STATUS, &ok);
    if (!ok) {
        char log[160] = "";
        glGetProgramInfoLog(p, sizeof log, NULL, log);
        snprintf(message, message_size, "GLSL: program %s does not link: %s", name, log);
        glDeleteProgram(p);
        return 0;
    }
    return p;
}

sphnb_gl_state *sphnb__gl_state_create(const char *version, char *message, size_t message_size)
{
    sphnb_gl_state *gs = calloc(1, sizeof *gs);
    if (!gs) {
        snprintf(message, message_size, "GLSL: out of memory");
        return NULL;
    }
    GLuint vert = compile(GL_VERTEX_SHADER, version, sphnb__shader_fullscreen_vert,
                          "fullscreen.vert", message, message_size);
    static const char *names[P_COUNT] = {"gridMap.frag",    "bitonicSort.frag",
                                         "bitonicTile.frag", "cellRanges.frag",
                                         "cellStarts.frag", "reorder.frag",
                                         "neighbourMap.frag"};
    const char *bodies[P_COUNT] = {sphnb__shader_gridMap_frag,    sphnb__shader_bitonicSort_frag,
                                   sphnb__shader_bitonicTile_frag, sphnb__shader_cellRanges_frag,
                                   sphnb__shader_cellStarts_frag, sphnb__shader_reorder_frag,
                                   sphnb__shader_neighbourMap_frag};
    int ok = vert != 0;
    for (int p = 0; ok && p < P_COUNT; p++) {
        gs->program[p] = link(vert, version, bodies[p], names[p], message, message_size);
        ok = gs->program[p] != 0;
    }
    if (vert) glDeleteShader(vert);
    if (!ok) {
        sphnb__gl_state_destroy(gs);
        return NULL;
    }
    glGenVertexArrays(1, &gs->vao);
    glBindVertexArray(gs->vao);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    GLuint sp = gs->program[P_SORT];
    gs->sort_entries = glGetUniformLocation(sp, "entries");
    gs->sort_width = glGetUniformLocation(sp, "widthLog2");
    gs->sort_distance = glGetUniformLocation(sp, "partnerDistance");
    gs->sort_block = glGetUniformLocation(sp, "blockSize");
    gs->sort_two = glGetUniformLocation(sp, "twoSteps");
    GLuint tp = gs->program[P_TILE];
    gs->tile_entries = glGetUniformLocation(tp, "entries");
    gs->tile_width = glGetUniformLocation(tp, "widthLog2");
    gs->tile_block = glGetUniformLocation(tp, "blockSize");
    GLenum err = glGetError();
    if (err != GL_NO_ERROR) {
        snprintf(message, message_size, "GLSL: GL error 0x%x while setting up", (unsigned)err);
        sphnb__gl_state_destroy(gs);
        return NULL;
    }
    return gs;
}

static void release_targets(sphnb_gl_state *gs)
{
    GLuint tex[] = {gs->tex_cells, gs->tex_offsets, gs->tex_sort[0], gs->tex_sort[1],
                    gs->tex_particles};
    glDeleteTextures(5, tex);
    glDeleteTextures(5, gs->tex_ranges);
    glDeleteTextures(8, gs->tex_nmap);
    glDeleteTextures(1, &gs->tex_roles);
    glDeleteTextures(1, &gs->tex_particle_roles[1]);
    glDeleteFramebuffers(1, &gs->fbo_particles_roles);
    gs->tex_roles = gs->tex_particle_roles[0] = gs->tex_particle_roles[1] = 0;
    gs->fbo_particles_roles = 0;
    glDeleteFramebuffers(2, gs->fbo_sort);
    glDeleteFramebuffers(1, &gs->fbo_ranges);
    glDeleteFramebuffers(1, &gs->fbo_particles);
    glDeleteFramebuffers(1, &gs->fbo_nmap);
    glDeleteTextures(1, &gs->tex_meta_next);
    glDeleteFramebuffers(1, &gs->fbo_nmap_next);
    gs->tex_meta_next = gs->fbo_nmap_next = 0;
    memset(gs->tex_ranges, 0, sizeof gs->tex_ranges);
    memset(gs->tex_nmap, 0, sizeof gs->tex_nmap);
    gs->tex_cells = gs->tex_offsets = gs->tex_sort[0] = gs->tex_sort[1] = gs->tex_particles = 0;
    gs->fbo_sort[0] = gs->fbo_sort[1] = gs->fbo_ranges = gs->fbo_particles = gs->fbo_nmap = 0;
    gs->size = 0;
}

static void release_table(sphnb_gl_state *gs);

void sphnb__gl_state_destroy(sphnb_gl_state *gs)
{
    if (!gs) return;
    release_targets(gs);
    release_table(gs);
    for (int p = 0; p < P_COUNT; p++)
        if (gs->program[p]) glDeleteProgram(gs->program[p]);
    if (gs->vao) glDeleteVertexArrays(1, &gs->vao);
    free(gs);
}

/* ---- textures and framebuffers ---- */

static GLuint texture(GLenum internal, GLenum format, GLenum type, GLsizei w, GLsizei h)
{
    GLuint t;
    glGenTextures(1, &t);
    glBindTexture(GL_TEXTURE_2D, t);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_BASE_LEVEL, 0);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glTexImage2D(GL_TEXTURE_2D, 0, (GLint)internal, w, h, 0, format, type, NULL);
    return t;
}

static GLuint uint_texture(GLsizei w, GLsizei h)
{
    return texture(GL_RGBA32UI, GL_RGBA_INTEGER, GL_UNSIGNED_INT, w, h);
}

static int framebuffer(GLuint *fbo, const GLuint *tex, int count)
{
    static const GLenum buffers[8] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1,
                                      GL_COLOR_ATTACHMENT2, GL_COLOR_ATTACHMENT3,
                                      GL_COLOR_ATTACHMENT4, GL_COLOR_ATTACHMENT5,
                                      GL_COLOR_ATTACHMENT6, GL_COLOR_ATTACHMENT7};
    glGenFramebuffers(1, fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, *fbo);
    for (int i = 0; i < count; i++)
        glFramebufferTexture2D(GL_FRAMEBUFFER, buffers[i], GL_TEXTURE_2D, tex[i], 0);
    glDrawBuffers(count, buffers);
    return glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
}

static int ensure_targets(sphnb_gl_state *gs, const sphnb_gl_job *job)
{
    if (gs->size == job->size && gs->width_log2 == job->width_log2) return 1;
    release_targets(gs);
    GLsizei w = (GLsizei)1 << job->width_log2, h = (GLsizei)job->height;
    gs->tex_cells = uint_texture(w, h);
    gs->tex_offsets = texture(GL_RGBA32F, GL_RGBA, GL_FLOAT, w, h);
    for (int i = 0; i < 2; i++) gs->tex_sort[i] = uint_texture(w, h);
    for (int i = 0; i < 5; i++) gs->tex_ranges[i] = uint_texture(w, h);
    gs->tex_particles = uint_texture(w, h);
    for (int i = 0; i < 8; i++) gs->tex_nmap[i] = uint_texture(w, h);
    gs->tex_meta_next = uint_texture(w, h);
    gs->tex_roles = texture(GL_RG32UI, GL_RG_INTEGER, GL_UNSIGNED_INT, w, h);
    gs->tex_particle_roles[0] = gs->tex_particles;
    gs->tex_particle_roles[1] = uint_texture(w, h);
    GLuint next[8];
    memcpy(next, gs->tex_nmap, 7 * sizeof *next);
    next[7] = gs->tex_meta_next;
    int ok = framebuffer(&gs->fbo_sort[0], &gs->tex_sort[0], 1) &&
             framebuffer(&gs->fbo_sort[1], &gs->tex_sort[1], 1) &&
             framebuffer(&gs->fbo_ranges, gs->tex_ranges, 5) &&
             framebuffer(&gs->fbo_particles, &gs->tex_particles, 1) &&
             framebuffer(&gs->fbo_particles_roles, gs->tex_particle_roles, 2) &&
             framebuffer(&gs->fbo_nmap, gs->tex_nmap, 8) &&
             framebuffer(&gs->fbo_nmap_next, next, 8);
    gs->size = job->size;
    gs->width_log2 = job->width_log2;
    gs->height = job->height;
    if (!ok) release_targets(gs);
    return ok;
}

static void release_table(sphnb_gl_state *gs)
{
    glDeleteTextures(1, &gs->tex_table);
    glDeleteFramebuffers(1, &gs->fbo_table);
    gs->tex_table = gs->fbo_table = 0;
    gs->table_size = 0;
}

static int ensure_table(sphnb_gl_state *gs, const sphnb_gl_job *job)
{
    if (!job->dense) return 1;
    if (gs->tex_table && gs->table_size == job->table_size &&
        gs->table_width_log2 == job->table_width_log2)
        return 1;
    release_table(gs);
    gs->tex_table = texture(GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT,
                            (GLsizei)1 << job->table_width_log2, (GLsizei)job->table_height);
    int ok = framebuffer(&gs->fbo_table, &gs->tex_table, 1);
    gs->table_size = job->table_size;
    gs->table_width_log2 = job->table_width_log2;
    if (!ok) release_table(gs);
    return ok;
}

/* ---- passes ---- */

static void bind_texture(GLuint program, const char *name, int unit, GLuint tex)
{
    glActiveTexture(GL_TEXTURE0 + (GLenum)unit);
    glBindTexture(GL_TEXTURE_2D, tex);
    glUniform1i(glGetUniformLocation(program, name), unit);
}

static void draw_size(GLuint fbo, int width_log2, uint32_t height)
{
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo);
    glViewport(0, 0, (GLsizei)1 << width_log2, (GLsizei)height);
    glDrawArrays(GL_TRIANGLES, 0, 3);
}

static void draw(const sphnb_gl_state *gs, GLuint fbo)
{
    draw_size(fbo, gs->width_log2, gs->height);
}

static void common_uniforms(GLuint p, const sphnb_gl_job *job)
{
    glUniform1i(glGetUniformLocation(p, "widthLog2"), job->width_log2);
    glUniform1ui(glGetUniformLocation(p, "particleCount"), job->n);
}

static double stamp(double *since)
{
    glFinish();
    double now = sphnb__now(), dt = now - *since;
    *since = now;
    return dt;
}

static void read_attachment(GLuint fbo, int attachment, const sphnb_gl_job *job, void *out)
{
    glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo);
    glReadBuffer(GL_COLOR_ATTACHMENT0 + (GLenum)attachment);
    glPixelStorei(GL_PACK_ALIGNMENT, 4);
    glReadPixels(0, 0, (GLsizei)1 << job->width_log2, (GLsizei)job->used_rows, GL_RGBA_INTEGER,
                 GL_UNSIGNED_INT, out);
}

static void neighbour_map(sphnb_gl_state *gs, sphnb_gl_job *job, double *t)
{
    GLuint p = gs->program[P_NMAP];
    glUseProgram(p);
    bind_texture(p, "entries", 0, gs->tex_sort[gs->sorted]);
    bind_texture(p, "particles", 1, gs->tex_particles);
    static const char *names[5] = {"ranges0", "ranges1", "ranges2", "ranges3", "ranges4"};
    for (int i = 0; i < 5; i++) bind_texture(p, names[i], 2 + i, gs->tex_ranges[i]);
    /* samplers that this draw does not read still get a texture of their
     * type, never one it renders to */
    bind_texture(p, "cellStarts", 7, job->dense ? gs->tex_table : gs->tex_particles);
    /* meta ping-pongs: draw c writes tex_nmap[7] (c even) or tex_meta_next
     * (c odd) and reads the other one */
    GLuint previous = job->chunk == 0 ? gs->tex_particles
                      : (job->chunk & 1) ? gs->tex_nmap[7]
                                         : gs->tex_meta_next;
    bind_texture(p, "previousMeta", 8, previous);
    bind_texture(p, "particleRoles", 9, gs->tex_particle_roles[1]);
    common_uniforms(p, job);
    glUniform1i(glGetUniformLocation(p, "filtered"), job->filtered);
    glUniform1i(glGetUniformLocation(p, "perParticle"), job->per_particle);
    glUniform1f(glGetUniformLocation(p, "bandTol"), job->band_tol);
    glUniform1i(glGetUniformLocation(p, "denseTable"), job->dense);
    glUniform1i(glGetUniformLocation(p, "tableWidthLog2"), job->table_width_log2);
    glUniform1ui(glGetUniformLocation(p, "tableSize"), job->table_size);
    glUniform1i(glGetUniformLocation(p, "rowCount"), job->row_count);
    glUniform2uiv(glGetUniformLocation(p, "rowLow"), job->row_count, &job->row_low[0][0]);
    glUniform2uiv(glGetUniformLocation(p, "rowHigh"), job->row_count, &job->row_high[0][0]);
    glUniform2iv(glGetUniformLocation(p, "rowCell"), job->row_count, &job->row_cell[0][0]);
    glUniform1f(glGetUniformLocation(p, "bandLow"), job->band_low);
    glUniform1f(glGetUniformLocation(p, "bandHigh"), job->band_high);
    glUniform1f(glGetUniformLocation(p, "wrap"), job->wrap);
    glUniform1ui(glGetUniformLocation(p, "firstRank"), job->chunk * SPHNB_GLSL_CHUNK);
    GLuint fbo = (job->chunk & 1) ? gs->fbo_nmap_next : gs->fbo_nmap;
    draw(gs, fbo);
    job->seconds[SPHNB_GLSL_NEIGHBOUR_MAP] += stamp(t);
    for (int i = 0; i < 7; i++) read_attachment(fbo, i, job, job->indices[i]);
    read_attachment(fbo, 7, job, job->meta);
    job->seconds[SPHNB_GLSL_READBACK] += stamp(t);
}

static void all_passes(sphnb_gl_state *gs, sphnb_gl_job *job, double *t)
{
    GLsizei w = (GLsizei)1 << job->width_log2;
    /* upload */
    glBindTexture(GL_TEXTURE_2D, gs->tex_cells);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, w, (GLsizei)job->used_rows, GL_RGBA_INTEGER,
                    GL_UNSIGNED_INT, job->cell_coords);
    glBindTexture(GL_TEXTURE_2D, gs->tex_offsets);
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, w, (GLsizei)job->used_rows, GL_RGBA, GL_FLOAT,
                    job->offsets);
    if (job->filtered) {
        glBindTexture(GL_TEXTURE_2D, gs->tex_roles);
        glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, w, (GLsizei)job->used_rows, GL_RG_INTEGER,
                        GL_UNSIGNED_INT, job->roles);
    }
    job->seconds[SPHNB_GLSL_UPLOAD] += stamp(t);

    /* grid map */
    GLuint p = gs->program[P_GRID];
    glUseProgram(p);
    bind_texture(p, "cellCoords", 0, gs->tex_cells);
    common_uniforms(p, job);
    glUniform3ui(glGetUniformLocation(p, "fieldShift"), job->field_shift[0], job->field_shift[1],
                 job->field_shift[2]);
    draw(gs, gs->fbo_sort[0]);
    job->seconds[SPHNB_GLSL_GRID_MAP] += stamp(t);

    /* bitonic sort: the steps 8, 4, 2, 1 of blocks >= 16 run as one pass
     * inside each tile, longer steps two per pass, the rest one per pass */
    GLuint sp = gs->program[P_SORT], tp = gs->program[P_TILE];
    glUseProgram(tp);
    glUniform1i(gs->tile_width, job->width_log2);
    glUniform1i(gs->tile_entries, 0);
    glUseProgram(sp);
    glUniform1i(gs->sort_width, job->width_log2);
    glUniform1i(gs->sort_entries, 0);
    glActiveTexture(GL_TEXTURE0);
    int src = 0;
    for (uint32_t block = 2; block <= job->size && block != 0; block <<= 1)
        for (uint32_t d = block >> 1; d > 0; d >>= 1) {
            glBindTexture(GL_TEXTURE_2D, gs->tex_sort[src]);
            if (block >= 16 && d == 8) {
                glUseProgram(tp);
                glUniform1ui(gs->tile_block, block);
                draw(gs, gs->fbo_sort[1 - src]);
                glUseProgram(sp);
                src = 1 - src;
                break;
            }
            int two = block >= 16 && d >= 32; /* d and d / 2, both outside the tile */
            glUniform1ui(gs->sort_distance, d);
            glUniform1ui(gs->sort_block, block);
            glUniform1i(gs->sort_two, two);
            draw(gs, gs->fbo_sort[1 - src]);
            src = 1 - src;
            if (two) d >>= 1;
        }
    gs->sorted = src;
    job->seconds[SPHNB_GLSL_SORT] += stamp(t);

    /* cell ranges: a dense table of cell starts, or per-cell row ranges */
    if (job->dense) {
        p = gs->program[P_STARTS];
        glUseProgram(p);
        bind_texture(p, "entries", 0, gs->tex_sort[src]);
        common_uniforms(p, job);
        glUniform1i(glGetUniformLocation(p, "tableWidthLog2"), job->table_width_log2);
        glUniform1ui(glGetUniformLocation(p, "tableSize"), job->table_size);
        draw_size(gs->fbo_table, job->table_width_log2, job->table_height);
    } else {
        p = gs->program[P_RANGES];
        glUseProgram(p);
        bind_texture(p, "entries", 0, gs->tex_sort[src]);
        common_uniforms(p, job);
        glUniform1i(glGetUniformLocation(p, "rowCount"), job->row_count);
        glUniform2uiv(glGetUniformLocation(p, "rowLow"), job->row_count, &job->row_low[0][0]);
        glUniform2uiv(glGetUniformLocation(p, "rowHigh"), job->row_count,
                      &job->row_high[0][0]);
        draw(gs, gs->fbo_ranges);
    }
    job->seconds[SPHNB_GLSL_CELL_RANGES] += stamp(t);

    /* reorder */
    p = gs->program[P_REORDER];
    glUseProgram(p);
    bind_texture(p, "entries", 0, gs->tex_sort[src]);
    bind_texture(p, "offsets", 1, gs->tex_offsets);
    bind_texture(p, "roles", 2, gs->tex_roles);
    common_uniforms(p, job);
    glUniform1i(glGetUniformLocation(p, "filtered"), job->filtered);
    glUniform1i(glGetUniformLocation(p, "perParticle"), job->per_particle);
    draw(gs, job->filtered || job->per_particle ? gs->fbo_particles_roles : gs->fbo_particles);
    job->seconds[SPHNB_GLSL_REORDER] += stamp(t);

    job->chunk = 0;
    neighbour_map(gs, job, t);
}

void sphnb__gl_run_job(sphnb_gl_state *gs, sphnb_gl_job *job)
{
    double t = sphnb__now();
    while (glGetError() != GL_NO_ERROR) {
    }
    if (job->op == 0 && (!ensure_targets(gs, job) || !ensure_table(gs, job))) {
        job->failed = 1;
        snprintf(job->message, sizeof job->message,
                 "GLSL: could not create the render targets of %u x %u texels",
                 1u << job->width_log2, job->height);
        return;
    }
    if (job->op == 0)
        all_passes(gs, job, &t);
    else if (job->op == 1)
        neighbour_map(gs, job, &t);
    else {
        read_attachment(gs->fbo_sort[gs->sorted], 0, job, job->sorted);
        job->seconds[SPHNB_GLSL_READBACK] += stamp(&t);
    }
    GLenum err = glGetError();
    if (err != GL_NO_ERROR) {
        job->failed = 1;
        snprintf(job->message, sizeof job->message,
                 "GLSL: OpenGL error 0x%x during a search (%s)", (unsigned)err,
                 err == GL_OUT_OF_MEMORY ? "out of GPU memory" : "internal error");
    }
}
