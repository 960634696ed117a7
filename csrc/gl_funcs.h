/* gl_funcs.h - the OpenGL 3.3 core functions the library calls, as one
 * X-macro list: X(return type, name, parameter list). gl.h expands it into
 * the function table that each backend fills through its own
 * get-proc-address (EGL: eglGetProcAddress, OSMesa: OSMesaGetProcAddress),
 * so the process never links a second GL implementation. */
#define SP_GL_FUNCS(X)                                                                   \
    X(const GLubyte *, GetString, (GLenum name))                                          \
    X(const GLubyte *, GetStringi, (GLenum name, GLuint index))                           \
    X(void, GetIntegerv, (GLenum pname, GLint * data))                                    \
    X(void, GetFloatv, (GLenum pname, GLfloat * data))                                    \
    X(GLenum, GetError, (void))                                                           \
    X(void, Enable, (GLenum cap))                                                         \
    X(void, Disable, (GLenum cap))                                                        \
    X(void, BlendFunc, (GLenum s, GLenum d))                                              \
    X(void, BlendEquation, (GLenum mode))                                                 \
    X(void, Viewport, (GLint x, GLint y, GLsizei w, GLsizei h))                           \
    X(void, Clear, (GLbitfield mask))                                                     \
    X(void, ClearColor, (GLfloat r, GLfloat g, GLfloat b, GLfloat a))                     \
    X(void, ClearDepth, (GLdouble d))                                                     \
    X(void, DepthFunc, (GLenum func))                                                     \
    X(void, DepthMask, (GLboolean flag))                                                  \
    X(void, Finish, (void))                                                               \
    X(void, Flush, (void))                                                                \
    X(void, PixelStorei, (GLenum pname, GLint param))                                     \
    X(void, GenTextures, (GLsizei n, GLuint * t))                                         \
    X(void, DeleteTextures, (GLsizei n, const GLuint *t))                                 \
    X(void, BindTexture, (GLenum target, GLuint t))                                       \
    X(void, ActiveTexture, (GLenum unit))                                                 \
    X(void, TexParameteri, (GLenum target, GLenum pname, GLint param))                    \
    X(void, TexImage2D, (GLenum target, GLint level, GLint ifmt, GLsizei w, GLsizei h,    \
                         GLint border, GLenum fmt, GLenum type, const void *data))        \
    X(void, TexSubImage2D, (GLenum target, GLint level, GLint x, GLint y, GLsizei w,      \
                            GLsizei h, GLenum fmt, GLenum type, const void *data))        \
    X(void, GetTexImage, (GLenum target, GLint level, GLenum fmt, GLenum type, void *px)) \
    X(void, ReadPixels, (GLint x, GLint y, GLsizei w, GLsizei h, GLenum fmt, GLenum type, \
                         void *px))                                                       \
    X(void, ReadBuffer, (GLenum src))                                                     \
    X(void, GenFramebuffers, (GLsizei n, GLuint * f))                                     \
    X(void, DeleteFramebuffers, (GLsizei n, const GLuint *f))                             \
    X(void, BindFramebuffer, (GLenum target, GLuint f))                                   \
    X(void, FramebufferTexture2D, (GLenum target, GLenum att, GLenum textarget,           \
                                   GLuint t, GLint level))                                \
    X(GLenum, CheckFramebufferStatus, (GLenum target))                                    \
    X(void, DrawBuffers, (GLsizei n, const GLenum *bufs))                                 \
    X(void, GenRenderbuffers, (GLsizei n, GLuint * r))                                    \
    X(void, DeleteRenderbuffers, (GLsizei n, const GLuint *r))                            \
    X(void, BindRenderbuffer, (GLenum target, GLuint r))                                  \
    X(void, RenderbufferStorage, (GLenum target, GLenum ifmt, GLsizei w, GLsizei h))      \
    X(void, FramebufferRenderbuffer, (GLenum target, GLenum att, GLenum rbt, GLuint r))   \
    X(void, ClearBufferfv, (GLenum buffer, GLint drawbuffer, const GLfloat *value))       \
    X(GLuint, CreateShader, (GLenum type))                                                \
    X(void, ShaderSource, (GLuint s, GLsizei n, const GLchar *const *src, const GLint *len)) \
    X(void, CompileShader, (GLuint s))                                                    \
    X(void, GetShaderiv, (GLuint s, GLenum pname, GLint * v))                             \
    X(void, GetShaderInfoLog, (GLuint s, GLsizei max, GLsizei * len, GLchar * log))       \
    X(void, DeleteShader, (GLuint s))                                                     \
    X(GLuint, CreateProgram, (void))                                                      \
    X(void, AttachShader, (GLuint p, GLuint s))                                           \
    X(void, LinkProgram, (GLuint p))                                                      \
    X(void, GetProgramiv, (GLuint p, GLenum pname, GLint * v))                            \
    X(void, GetProgramInfoLog, (GLuint p, GLsizei max, GLsizei * len, GLchar * log))      \
    X(void, DeleteProgram, (GLuint p))                                                    \
    X(void, UseProgram, (GLuint p))                                                       \
    X(GLint, GetUniformLocation, (GLuint p, const GLchar *name))                          \
    X(void, Uniform1fv, (GLint loc, GLsizei n, const GLfloat *v))                         \
    X(void, Uniform2fv, (GLint loc, GLsizei n, const GLfloat *v))                         \
    X(void, Uniform3fv, (GLint loc, GLsizei n, const GLfloat *v))                         \
    X(void, Uniform4fv, (GLint loc, GLsizei n, const GLfloat *v))                         \
    X(void, Uniform1i, (GLint loc, GLint v))                                              \
    X(void, UniformMatrix4fv, (GLint loc, GLsizei n, GLboolean tr, const GLfloat *v))     \
    X(void, GenVertexArrays, (GLsizei n, GLuint * a))                                     \
    X(void, DeleteVertexArrays, (GLsizei n, const GLuint *a))                             \
    X(void, BindVertexArray, (GLuint a))                                                  \
    X(void, GenBuffers, (GLsizei n, GLuint * b))                                          \
    X(void, DeleteBuffers, (GLsizei n, const GLuint *b))                                  \
    X(void, BindBuffer, (GLenum target, GLuint b))                                        \
    X(void, BufferData, (GLenum target, GLsizeiptr size, const void *data, GLenum usage)) \
    X(void, VertexAttribPointer, (GLuint i, GLint size, GLenum type, GLboolean norm,      \
                                  GLsizei stride, const void *ptr))                       \
    X(void, EnableVertexAttribArray, (GLuint i))                                          \
    X(void, DisableVertexAttribArray, (GLuint i))                                         \
    X(void, BindAttribLocation, (GLuint p, GLuint i, const GLchar *name))                 \
    X(void, DrawArrays, (GLenum mode, GLint first, GLsizei count))                        \
    X(void, DrawElements, (GLenum mode, GLsizei count, GLenum type, const void *indices)) \
    X(void, GenQueries, (GLsizei n, GLuint * q))                                          \
    X(void, DeleteQueries, (GLsizei n, const GLuint *q))                                  \
    X(void, BeginQuery, (GLenum target, GLuint q))                                        \
    X(void, EndQuery, (GLenum target))                                                    \
    X(void, GetQueryObjectui64v, (GLuint q, GLenum pname, GLuint64 * v))

/* Optional (KHR_debug): may be NULL. */
#define SP_GL_FUNCS_OPTIONAL(X)                                                          \
    X(void, DebugMessageCallback, (GLDEBUGPROC cb, const void *user))                     \
    X(void, DebugMessageControl, (GLenum src, GLenum type, GLenum sev, GLsizei n,         \
                                  const GLuint *ids, GLboolean enabled))
