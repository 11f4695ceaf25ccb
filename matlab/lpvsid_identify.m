function model = lpvsid_identify(u, y, mu, varargin)
%LPVSID_IDENTIFY Identify an LPV or LTI state-space model with lpvsid.
%
%   MODEL = LPVSID_IDENTIFY(U, Y, MU, 'Name', Value, ...) identifies a
%   model from inputs U, outputs Y and scheduling MU, each samples x
%   channels, as the PBSID toolbox takes them (MU's first column is 1; []
%   for an LTI method). For several experiments (records with the same
%   channels; no data window spans two of them) give cell arrays of
%   matrices, one per experiment. The work is done by the lpvsid binary
%   ($LPVSID_BIN, else `lpvsid` on the PATH) through MAT-files: no MEX
%   compiler is needed. An error of the binary is a MATLAB error
%   (identifier lpvsid:cli) carrying its one-line message.
%
%   MODEL is a struct in the toolbox's layout:
%     A        [A1 ... Am], n x n*m; B, C, D, K likewise (a matrix that
%              does not vary is stored once: B is n x r when constant)
%     m, r     the scheduling channels and the inputs
%     Ts       the sample time (0: unknown)
%     u0, y0   the operating point (zeros for none)
%     info     one line on the layout
%     provenance       the method, windows, order, regularisation, route,
%                      each regression's lambda (the model file's "method")
%     singular_values  those the order was chosen from
%     provenance_json  the same as text (lpvsid_validate passes it on)
%   so that x(k+1) = A kron(mu(k), x(k)) + B kron(mu(k), u(k)) +
%   K kron(mu(k), e(k)) and y(k) = C kron(mu(k), x(k)) + D kron(mu(k), u(k))
%   + e(k). lpvsid_to_idafflpv(MODEL) makes the toolbox's idafflpv object.
%
%   Options (the names of `lpvsid identify`'s flags without the dashes;
%   `lpvsid identify --help` says more):
%     'method'      lti-pbsid, lti-pbsid-opt, lpv-pbsid, lpv-pbsid-opt
%                   (default), periodic-pbsid, periodic-pbsid-opt
%     'past'        past window p (default 3), or 'auto' (p in 2..8 by
%                   the held-out last quarter)
%     'future'      future window f (default 3; PBSIDopt needs f <= p), or
%                   'auto' (f = p)
%     'order'       model order n (default: the largest gap in the
%                   singular values)
%     'reg'         LPV regularisation: 'none' (default), 'tikhonov:VALUE',
%                   'tikhonov:gcv', 'tikhonov:lcurve', 'tsvd:RANK',
%                   'tsvd:gcv', 'tsvd:lcurve', 'bpdn:VALUE', 'bpdn:cv'
%     'form'        LPV: 'auto' (default), 'kernel' or 'primal'
%     'structure'   which of B, C, D, K vary, e.g. 'B=pv,C=const,D=const,K=pv'
%     'bilinear'    true: bilinear identification, mu = [1; u] (default false)
%     'select'      LPV kernel row selection: keep this many rows
%     'select-tol'  LPV kernel row selection: keep rows until the residual
%                   falls below this fraction of the largest diagonal
%     'low-rank'    LPV kernel routes' low-rank factorisation: 'auto'
%                   (default), 'off', 'always'
%     'backend'     'auto' (default), 'cpu' or 'gpu'
%     'period'      periodic methods: the scheduling period in samples
%     'nu1', 'nu2'  periodic methods: CCA regularisation (defaults 1e-10, 1e-4)
%     'almost-periodic'  periodic: the almost-periodic grouping tolerance
%     'basis'       periodic: 'cca' (default), 'refined' or 'auto'
%     'cca'         periodic: 'kernel' (default) or 'explicit'
%     'constant-a'  periodic: true for a constant A (default false)
%     'no-feedthrough'  true: D = 0 (default false: D is estimated)
%     'scale'       true: channels scaled to unit variance for the
%                   identification (default false)
%     'offsets'     'none' (default) or 'estimate' (the means removed and
%                   recorded in u0, y0)
%     'memory-limit-gib'  refuse problems estimated above this (default 8)
%     'refine'      'none' (default), 'pem' or 'oe': prediction-error
%                   refinement of the subspace model
%     'refine-iterations'  the refinement's most steps (default 50)
%     'refine-tolerance'   its relative cost decrease to stop (default 1e-4)
%     'refine-floor'       its weight's eigenvalue floor (default 1e-3)
%     'refine-weight'      'ml' (default) or 'start'
%     'initial-state'      'estimate' (default) or 'zero'
%     'verbose'     true: print what `lpvsid identify` prints (the route, the
%                   singular values, each regression's choice)
%   Switches take true (given) or false (left out); numbers are passed
%   exactly; underscores may stand for the dashes ('refine_iterations').
%
%   Example:
%     model = lpvsid_identify(u, y, mu, 'method', 'lpv-pbsid-opt', ...
%       'past', 3, 'future', 3, 'order', 4, 'reg', 'tikhonov:gcv');
%     vaf = lpvsid_validate(model, uv, yv, muv)
%
%   See also LPVSID_VALIDATE, LPVSID_SIMULATE, LPVSID_MONTECARLO,
%   LPVSID_TO_IDAFFLPV.
if nargin < 2
  error('lpvsid:usage', 'lpvsid: usage: model = lpvsid_identify(u, y, mu, ''Name'', Value, ...)');
end
if nargin < 3
  mu = [];
end
[args, p] = lpvsid_options(varargin, {'method', 'past', 'future', 'data', 'out', 'inputs', 'outputs', 'scheduling'});
for reserved = {'data', 'out', 'inputs', 'outputs', 'scheduling'}
  if isfield(p, reserved{1})
    error('lpvsid:options', 'lpvsid: option ''%s'' is set by lpvsid_identify itself (give the data as u, y, mu)', reserved{1});
  end
end
method = field(p, 'method', 'lpv-pbsid-opt');
past = field(p, 'past', 3);
future = field(p, 'future', 3);
[dir, cleanup] = lpvsid_scratch(); %#ok<ASGLU>
data = lpvsid_write_data(dir, 'data', u, y, mu);
json = fullfile(dir, 'model.json');
mat = fullfile(dir, 'model.mat');
windows = lpvsid_options({'past', past, 'future', future}, {});
printed = lpvsid_call([{'identify'}, data, {'--method', method}, windows, args, {'--out', json}]);
if any(strcmp(args, '--verbose'))
  % What `lpvsid identify` prints: the route, the singular values, each
  % regression's choice with its GCV curve.
  % (Not its last line, which names the temporary model file.)
  fprintf('%s', regexprep(printed, '(^|\n)model written to [^\n]*\n?', '$1'));
end
lpvsid_call({'export', '--model', json, '--to', 'mat', '--out', mat});
model = lpvsid_read_model(mat);
end

function v = field(s, name, default)
if isfield(s, name)
  v = s.(name);
else
  v = default;
end
end
